//! `cargo run -p mcaptools --example plot -- RUN.mcap OUT.png /node/port[:field]...`:
//! the plot command without the CLI (and its zenoh build).
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [rec, out, sel @ ..] = args.as_slice() else {
        return Err("usage: plot RUN.mcap OUT.png|OUT.svg /node/port[:field]...".into());
    };
    let rec = mcaptools::Recording::open(rec.as_ref())?;
    let sel = rec.select(sel)?;
    mcaptools::plot::plot(&rec, &sel, out.as_ref(), &Default::default())?;
    Ok(())
}
