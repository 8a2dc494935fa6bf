// A screenshot of a recording as Lichtblick (the open-source fork of Foxglove Studio) shows
// it with a given layout: serves a Lichtblick web build, the recording (with HTTP range
// requests, as Lichtblick's "Remote file" source reads it) and the layout (as the build's
// default layout, the mechanism of Lichtblick's own Docker image), opens it in headless
// Chromium through puppeteer-core, plays it (or seeks to a time), and writes a PNG of the
// whole window. Made for the README's picture of the default run: tools/foxglove_frame.sh
// drives it; docs/foxglove.md, "A picture of the scene", says how to build the app.
//
//   node tools/foxglove_frame/shot.mjs --app LICHTBLICK/web/.webpack \
//       (--mcap RUN.mcap | --ws ws://127.0.0.1:8765) --layout LAYOUT.json --out frame.png \
//       [--time T] [--chromium /usr/bin/chromium] [--width 1200] [--height 640] [--wait-s 20]
//
// Without --time it plays the recording from the start to its end, as a user presses play,
// and shows the last frame; with --time T it opens paused at simulation time T. With --ws
// (a run's live view, `asesim run ... --live`; Lichtblick 1.22 or later, which speaks the
// server's foxglove.sdk.v1) it connects as Foxglove WebSocket and takes the picture
// --wait-s seconds after the page has loaded.
// --alerts FILE.txt also writes the viewer's Alerts list (what the player refused: a
// channel whose schema it cannot parse, ...) to FILE.txt, "none" if empty, and exits 2
// when there are alerts.
//
// Needs: Node 20, `npm ci --prefix tools/foxglove_frame` (puppeteer-core, pinned), a Chromium
// (Debian: apt-get install chromium). Nothing here is a test prerequisite.

import { createReadStream, promises as fs } from "node:fs";
import http from "node:http";
import path from "node:path";
import process from "node:process";

import puppeteer from "puppeteer-core";

function parseArgs(argv) {
  const args = {
    chromium: "/usr/bin/chromium",
    width: 1200,
    height: 640,
    waitS: 20,
  };
  for (let i = 0; i < argv.length; i++) {
    const key = argv[i];
    const value = argv[i + 1];
    if (value === undefined) {
      throw new Error(`${key} needs a value`);
    }
    i++;
    switch (key) {
      case "--app": args.app = value; break;
      case "--mcap": args.mcap = value; break;
      case "--ws": args.ws = value; break;
      case "--layout": args.layout = value; break;
      case "--out": args.out = value; break;
      case "--chromium": args.chromium = value; break;
      case "--time": args.time = Number(value); break;
      case "--width": args.width = Number(value); break;
      case "--height": args.height = Number(value); break;
      case "--wait-s": args.waitS = Number(value); break;
      case "--alerts": args.alerts = value; break;
      default: throw new Error(`unknown option ${key}`);
    }
  }
  for (const need of ["app", "layout", "out"]) {
    if (args[need] === undefined) {
      throw new Error(`--${need} is required`);
    }
  }
  if ((args.mcap === undefined) === (args.ws === undefined)) {
    throw new Error("give one of --mcap FILE and --ws URL");
  }
  if (args.time !== undefined && !(Number.isFinite(args.time) && args.time >= 0)) {
    throw new Error(`--time must be a time in seconds >= 0, got ${args.time}`);
  }
  return args;
}

const MIME = {
  ".html": "text/html; charset=utf-8",
  ".js": "text/javascript",
  ".mjs": "text/javascript",
  ".css": "text/css",
  ".json": "application/json",
  ".wasm": "application/wasm",
  ".png": "image/png",
  ".svg": "image/svg+xml",
  ".ttf": "font/ttf",
  ".woff": "font/woff",
  ".woff2": "font/woff2",
};

// Serves `app` as the web root (index.html with the layout put in as the default layout)
// and `mcap` at /NAME.mcap (its own name, which the app bar shows) with Range support.
async function serve(app, mcap, layoutJson) {
  const mcapPath = mcap === undefined ? undefined : `/${encodeURIComponent(path.basename(mcap))}`;
  const indexTemplate = await fs.readFile(path.join(app, "index.html"), "utf8");
  const placeholder = "/*LICHTBLICK_SUITE_DEFAULT_LAYOUT_PLACEHOLDER*/";
  if (!indexTemplate.includes(placeholder)) {
    throw new Error(`${app}/index.html has no ${placeholder}: not a Lichtblick web build?`);
  }
  const index = indexTemplate.replace(placeholder, layoutJson);
  const mcapSize = mcap === undefined ? 0 : (await fs.stat(mcap)).size;
  const server = http.createServer(async (req, res) => {
    const url = new URL(req.url, "http://localhost");
    if (url.pathname === mcapPath) {
      const range = /^bytes=(\d*)-(\d*)$/.exec(req.headers.range ?? "");
      const headers = {
        "Accept-Ranges": "bytes",
        "Content-Type": "application/octet-stream",
        "Access-Control-Allow-Origin": "*",
        "Access-Control-Expose-Headers": "Accept-Ranges, Content-Length, Content-Range",
      };
      if (req.method === "HEAD") {
        res.writeHead(200, { ...headers, "Content-Length": mcapSize });
        res.end();
        return;
      }
      if (range) {
        const start = range[1] === "" ? mcapSize - Number(range[2]) : Number(range[1]);
        const end = range[1] !== "" && range[2] !== "" ? Math.min(Number(range[2]), mcapSize - 1) : mcapSize - 1;
        res.writeHead(206, {
          ...headers,
          "Content-Length": end - start + 1,
          "Content-Range": `bytes ${start}-${end}/${mcapSize}`,
        });
        createReadStream(mcap, { start, end }).pipe(res);
      } else {
        res.writeHead(200, { ...headers, "Content-Length": mcapSize });
        createReadStream(mcap).pipe(res);
      }
      return;
    }
    let file = path.join(app, path.normalize(decodeURIComponent(url.pathname)));
    if (!file.startsWith(path.resolve(app))) {
      res.writeHead(403);
      res.end();
      return;
    }
    if (url.pathname === "/" || url.pathname === "/index.html") {
      res.writeHead(200, { "Content-Type": MIME[".html"] });
      res.end(index);
      return;
    }
    try {
      const stat = await fs.stat(file);
      if (stat.isDirectory()) {
        file = path.join(file, "index.html");
      }
      res.writeHead(200, { "Content-Type": MIME[path.extname(file)] ?? "application/octet-stream" });
      createReadStream(file).pipe(res);
    } catch {
      // A client-side route: the app's index.
      res.writeHead(200, { "Content-Type": MIME[".html"] });
      res.end(index);
    }
  });
  await new Promise((resolve) => server.listen(0, "127.0.0.1", resolve));
  return server;
}

// The recording served at base: played to its end, or opened paused at args.time.
async function recorded(page, args, base, mcap) {
  const file = `${base}/${encodeURIComponent(path.basename(mcap))}`;
  let url = `${base}/?ds=remote-file&ds.url=${encodeURIComponent(file)}`;
  if (args.time !== undefined) {
    const seconds = Math.floor(args.time);
    const nanos = Math.round((args.time - seconds) * 1e9);
    const iso = new Date(seconds * 1000).toISOString().replace(/\.\d{3}Z$/, "");
    url += `&time=${encodeURIComponent(`${iso}.${String(nanos).padStart(9, "0")}Z`)}`;
  }
  console.error(`opening ${url}`);
  await page.goto(url, { waitUntil: "networkidle0", timeout: 120_000 });
  const play = await page.waitForSelector('[data-testid="play-button"]:not([disabled])', {
    timeout: 120_000,
  });
  await closeLeftSidebar(page);
  // Let the panels load the file's data (the plots read it whole).
  await new Promise((resolve) => setTimeout(resolve, args.waitS * 1000));
  const playing = async () =>
    (await page.$eval('[data-testid="play-button"]', (b) => b.getAttribute("title"))) === "Pause";
  if (args.time === undefined) {
    await play.click();
    const t0 = Date.now();
    await new Promise((resolve) => setTimeout(resolve, 1000));
    while (await playing()) {
      if (Date.now() - t0 > 600_000) {
        throw new Error("playback did not reach the end in 10 min");
      }
      await new Promise((resolve) => setTimeout(resolve, 200));
    }
    await new Promise((resolve) => setTimeout(resolve, 3000));
  }
}

// A live view (asesim run --live): connected as Foxglove WebSocket; the picture is taken
// --wait-s seconds after the page has loaded (a live connection has no playback time to
// wait for), so pace the run (--realtime) to be still going then.
async function live(page, args, base) {
  const url = `${base}/?ds=foxglove-websocket&ds.url=${encodeURIComponent(args.ws)}`;
  console.error(`opening ${url}`);
  await page.goto(url, { waitUntil: "domcontentloaded", timeout: 120_000 });
  await closeLeftSidebar(page);
  await new Promise((resolve) => setTimeout(resolve, args.waitS * 1000));
}

async function closeLeftSidebar(page) {
  const sidebar = await page.waitForSelector('[data-testid="left-sidebar-button"]', { timeout: 120_000 });
  if ((await sidebar.evaluate((b) => b.getAttribute("aria-label") ?? "")).startsWith("Hide")) {
    await sidebar.click();
  }
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const app = path.resolve(args.app);
  const mcap = args.mcap === undefined ? undefined : path.resolve(args.mcap);
  const layout = JSON.parse(await fs.readFile(args.layout, "utf8"));
  const server = await serve(app, mcap, JSON.stringify(layout));
  const port = server.address().port;
  const base = `http://127.0.0.1:${port}`;

  const browser = await puppeteer.launch({
    executablePath: args.chromium,
    headless: true,
    args: [
      "--no-sandbox",
      // WebGL without a GPU (the 3D panel needs WebGL 2)
      "--use-angle=swiftshader",
      "--enable-unsafe-swiftshader",
      "--ignore-gpu-blocklist",
      `--window-size=${args.width},${args.height}`,
    ],
    defaultViewport: { width: args.width, height: args.height, deviceScaleFactor: 1 },
  });
  try {
    const page = await browser.newPage();
    page.on("console", (msg) => {
      if (msg.type() === "error" || msg.type() === "warn") {
        console.error(`[viewer ${msg.type()}] ${msg.text()}`);
      }
    });
    page.on("pageerror", (err) => console.error(`[viewer page error] ${err.message}`));
    // The app's settings (LocalStorageAppConfiguration): time shown in seconds, light theme,
    // no start-up dialogs.
    await page.evaluateOnNewDocument(() => {
      const set = (key, value) =>
        localStorage.setItem(`studio.app-configuration.${key}`, JSON.stringify(value));
      set("time.format", "SEC");
      set("colorScheme", "light");
      set("launchPreference", "web");
      set("ui.open-dialog-startup", false);
      set("telemetry.telemetryEnabled", false);
      set("telemetry.crashReportingEnabled", false);
    });
    // Without --time: opened at the start, played at 1x to the end (as a user presses
    // play: the log panel shows everything logged). With --time T: opened paused at
    // simulation time T (log time T s since the epoch: the exact frame; the log panel
    // then shows the last message before T only). The left sidebar is closed, so that the
    // panels get the width.
    if (args.ws !== undefined) {
      await live(page, args, base);
    } else {
      await recorded(page, args, base, mcap);
    }
    // No tooltip in the picture: the pointer off every button.
    await page.mouse.move(5, Math.round(args.height / 2));
    await new Promise((resolve) => setTimeout(resolve, 1000));
    const shown = await page
      .$eval('[data-testid="PlaybackTime-text"] input', (i) => `${i.value} s`)
      .catch(() => "(no playback time: a live view)");
    console.error(`showing simulation time ${shown}`);
    await page.screenshot({ path: args.out, type: "png" });
    console.error(`${args.out}: written`);
    if (args.alerts !== undefined) {
      // The left sidebar's Alerts tab (opened now, after the screenshot).
      const opened = await page.evaluate(() => {
        const tab = [...document.querySelectorAll('[role="tab"]')].find((t) =>
          (t.textContent ?? "").trim().startsWith("Alerts"),
        );
        tab?.click();
        return tab !== undefined;
      });
      if (!opened) {
        const sidebar = await page.$('[data-testid="left-sidebar-button"]');
        await sidebar?.click();
        await new Promise((resolve) => setTimeout(resolve, 500));
        await page.evaluate(() => {
          const tab = [...document.querySelectorAll('[role="tab"]')].find((t) =>
            (t.textContent ?? "").trim().startsWith("Alerts"),
          );
          tab?.click();
        });
      }
      await new Promise((resolve) => setTimeout(resolve, 1000));
      // Each alert is an accordion: its message as the summary's title, then details.
      const items = await page.evaluate(() =>
        [...document.querySelectorAll(".MuiAccordion-root")].map((a) => {
          const title = a.querySelector(".MuiAccordionSummary-root")?.getAttribute("title") ?? "";
          const details = (a.querySelector(".MuiAccordionDetails-root")?.textContent ?? "").trim();
          return details.length > 0 ? `${title}: ${details}` : title;
        }),
      );
      const text = items.length === 0 ? "none" : items.join("\n");
      await fs.writeFile(args.alerts, text + "\n");
      console.error(`alerts: ${text}`);
      if (items.length > 0) {
        process.exitCode = 2;
      }
    }
  } finally {
    await browser.close();
    server.close();
  }
}

main().catch((err) => {
  console.error(`shot.mjs: ${err.message}`);
  process.exit(1);
});
