//! Bad input: each error names the file, the block and the field, and says what is
//! wrong.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod util;
use util::{library_path, load_err};

fn out() -> &'static str {
    r#"
    [[output]]
    port = "s"
    kind = "FcsSignals"
    signals = ["u"]
    [[block]]
    name = "u"
    type = "step"
    value = 1.0
    "#
}

fn expect(text: &str, parts: &[&str]) {
    let e = load_err(text);
    assert!(e.contains("diagram.toml"), "no file in: {e}");
    for p in parts {
        assert!(e.contains(p), "'{p}' not in: {e}");
    }
}

#[test]
fn unknown_block_type() {
    expect(
        &format!(
            "{}\n[[block]]\nname = \"f\"\ntype = \"lagg\"\ninput = \"u\"\n",
            out()
        ),
        &["block 'f'", "type", "unknown block type 'lagg'"],
    );
}

#[test]
fn missing_parameter() {
    expect(
        &format!(
            "{}\n[[block]]\nname = \"f\"\ntype = \"lag\"\ninput = \"u\"\n",
            out()
        ),
        &["block 'f'", "tau_s", "missing parameter"],
    );
}

#[test]
fn unknown_field() {
    expect(
        &format!("{}\n[[block]]\nname = \"f\"\ntype = \"lag\"\ninput = \"u\"\ntau_s = 1.0\ntua_s = 1.0\n", out()),
        &["block 'f'", "tua_s", "unknown field for block type 'lag'"],
    );
}

#[test]
fn wire_to_a_port_that_does_not_exist() {
    let lib = library_path();
    let head = format!("include = [\"{}\"]\n{}", lib.display(), out());
    expect(
        &format!("{head}\n[[block]]\nname = \"act\"\ntype = \"servo1\"\ninputs = {{ cmdd = \"u\" }}\nparams = {{ bandwidth_rad_s = 1.0, pos_max = 1.0, rate_max = 1.0 }}\n"),
        &["block 'act'", "inputs.cmdd", "subsystem 'servo1' has no input 'cmdd'"],
    );
    // Reading an output the subsystem does not have.
    expect(
        &format!("{head}\n[[block]]\nname = \"act\"\ntype = \"servo1\"\ninputs = {{ cmd = \"u\" }}\nparams = {{ bandwidth_rad_s = 1.0, pos_max = 1.0, rate_max = 1.0 }}\n[[block]]\nname = \"g\"\ntype = \"gain\"\ninput = \"act.poss\"\ngain = 1.0\n"),
        &["block 'g'", "input", "no signal 'act.poss'"],
    );
    // An input left unwired.
    expect(
        &format!("{head}\n[[block]]\nname = \"act\"\ntype = \"servo1\"\nparams = {{ bandwidth_rad_s = 1.0, pos_max = 1.0, rate_max = 1.0 }}\n"),
        &["block 'act'", "inputs.cmd", "input 'cmd' of subsystem 'servo1' is not wired"],
    );
    // A missing subsystem parameter.
    expect(
        &format!("{head}\n[[block]]\nname = \"act\"\ntype = \"servo1\"\ninputs = {{ cmd = \"u\" }}\nparams = {{ bandwidth_rad_s = 1.0, pos_max = 1.0 }}\n"),
        &["block 'act'", "params.rate_max", "missing parameter 'rate_max'"],
    );
}

#[test]
fn subsystem_that_instantiates_itself() {
    let direct = r#"
        [subsystem.loop_a]
        inputs = ["x"]
        outputs = { y = "inner" }
        [[subsystem.loop_a.block]]
        name = "inner"
        type = "loop_a"
        inputs = { x = "x" }
    "#;
    expect(
        &format!(
            "{}\n[[block]]\nname = \"top\"\ntype = \"loop_a\"\ninputs = {{ x = \"u\" }}\n{direct}",
            out()
        ),
        &[
            "block 'top/inner'",
            "type",
            "subsystem 'loop_a' instantiates itself (loop_a -> loop_a)",
        ],
    );
    let indirect = r#"
        [subsystem.a]
        inputs = ["x"]
        outputs = { y = "b1" }
        [[subsystem.a.block]]
        name = "b1"
        type = "b"
        inputs = { x = "x" }
        [subsystem.b]
        inputs = ["x"]
        outputs = { y = "a1" }
        [[subsystem.b.block]]
        name = "a1"
        type = "a"
        inputs = { x = "x" }
    "#;
    expect(
        &format!(
            "{}\n[[block]]\nname = \"top\"\ntype = \"a\"\ninputs = {{ x = \"u\" }}\n{indirect}",
            out()
        ),
        &[
            "block 'top/b1/a1'",
            "subsystem 'a' instantiates itself (a -> b -> a)",
        ],
    );
}

#[test]
fn improper_and_unstable_transfer_functions() {
    expect(
        &format!("{}\n[[block]]\nname = \"g\"\ntype = \"transfer_function\"\ninput = \"u\"\nnum = [1.0, 2.0, 3.0]\nden = [1.0, 1.0]\n", out()),
        &["block 'g'", "num", "improper transfer function", "a proper one is required"],
    );
    expect(
        &format!("{}\n[[block]]\nname = \"g\"\ntype = \"transfer_function\"\ninput = \"u\"\nnum = [1.0]\nden = [1.0, -2.0]\n", out()),
        &["block 'g'", "den", "unstable", "pole at 2.0"],
    );
    expect(
        &format!("{}\n[[block]]\nname = \"g\"\ntype = \"discrete_tf\"\ninput = \"u\"\nsample_period_s = 0.01\nnum = [1.0]\nden = [1.0, -1.5]\n", out()),
        &["block 'g'", "den", "unstable", "unit circle"],
    );
}

#[test]
fn limit_with_min_greater_than_max() {
    expect(
        &format!("{}\n[[block]]\nname = \"s\"\ntype = \"saturation\"\ninput = \"u\"\nmin = 1.0\nmax = -1.0\n", out()),
        &["block 's'", "min", "min (1) is greater than max (-1)"],
    );
    expect(
        &format!("{}\n[[block]]\nname = \"i\"\ntype = \"integrator\"\ninput = \"u\"\nmin = 2.0\nmax = 1.0\n", out()),
        &["block 'i'", "min", "greater than max"],
    );
}

#[test]
fn algebraic_loop_and_unknown_signal() {
    expect(
        &format!("{}\n[[block]]\nname = \"e\"\ntype = \"sum\"\ninputs = [\"u\", \"k\"]\nsigns = \"+-\"\n[[block]]\nname = \"k\"\ntype = \"gain\"\ninput = \"e\"\ngain = 2.0\n", out()),
        &["algebraic loop", "e -> k -> e"],
    );
    expect(
        &format!(
            "{}\n[[block]]\nname = \"k\"\ntype = \"gain\"\ninput = \"v\"\ngain = 2.0\n",
            out()
        ),
        &["block 'k'", "input", "no signal 'v'"],
    );
}

#[test]
fn units_that_disagree() {
    let lib = library_path();
    expect(
        &format!("{}\n[[block]]\nname = \"a\"\ntype = \"constant\"\nvalue = 1.0\nunit = \"rad\"\n[[block]]\nname = \"b\"\ntype = \"constant\"\nvalue = 1.0\nunit = \"deg\"\n[[block]]\nname = \"s\"\ntype = \"sum\"\ninputs = [\"a\", \"b\"]\n", out()),
        &["block 's'", "inputs[1]", "'b' is in 'deg'", "'rad'"],
    );
    expect(
        &format!("include = [\"{}\"]\n{}\n[[block]]\nname = \"a\"\ntype = \"constant\"\nvalue = 1.0\nunit = \"deg/s\"\n[[block]]\nname = \"z\"\ntype = \"constant\"\nvalue = 0.0\nunit = \"rad/s\"\n[[block]]\nname = \"gyro\"\ntype = \"rate_gyro\"\ninputs = {{ rigid = \"a\", elastic = \"z\" }}\n", lib.display(), out()),
        &["block 'gyro'", "inputs.rigid", "'rad/s'", "'deg/s'"],
    );
}

#[test]
fn module_ports_name_the_message_field() {
    expect(
        "[[input]]\nport = \"pilot\"\nkind = \"PilotCommand\"\nfields = { roll_rate_cmd_rad_s = \"p\" }\n",
        &["input[0].kind", "unknown message kind 'PilotCommand'"],
    );
    expect(
        "[[input]]\nport = \"pilot\"\nkind = \"PilotCommands\"\nfields = { roll_rate_rad_s = \"p\" }\n",
        &["input[0].fields.roll_rate_rad_s", "PilotCommands has no field 'roll_rate_rad_s'"],
    );
    expect(
        &format!("{}\n[[output]]\nport = \"c\"\nkind = \"ControlInputs\"\nfields = {{ elevator_rad = \"u\", aileron_rad = \"u\", rudder_rad = \"u\" }}\n", out()),
        &["output[1].fields.throttle", "field 'throttle' of ControlInputs is not fed"],
    );
    // A signal with a stated unit into a field whose name states another.
    expect(
        &format!("{}\n[[block]]\nname = \"d\"\ntype = \"constant\"\nvalue = 1.0\nunit = \"deg\"\n[[output]]\nport = \"c\"\nkind = \"ControlInputs\"\nfields = {{ elevator_rad = \"d\", aileron_rad = \"u\", rudder_rad = \"u\", throttle = \"u\" }}\n", out()),
        &["output[1].fields.elevator_rad", "'d' is in 'deg', the field needs 'rad'"],
    );
}

#[test]
fn sample_period_not_a_multiple_of_the_step() {
    // Found at the first step boundary (the step is not known before the run).
    let m = util::load(&format!(
        "{}\n[[block]]\nname = \"h\"\ntype = \"zero_order_hold\"\ninput = \"u\"\nsample_period_s = 0.015\n",
        out()
    ))
    .unwrap();
    let mut p = lockstep::Participant::new("fcs", Box::new(m), 0.0, 0.01, 10).unwrap();
    let e = p.advance(&mut Vec::new()).unwrap_err().to_string();
    for part in [
        "diagram.toml",
        "block 'h'",
        "sample_period_s = 0.015",
        "not a whole multiple of the step dt = 0.01",
    ] {
        assert!(e.contains(part), "'{part}' not in: {e}");
    }
}
