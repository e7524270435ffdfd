// Opens Foxglove Studio's web build (index.html, served with the log) in Debian's headless
// Chromium: node open_layout.mjs URL OUT.png [CANVAS_WAIT_S]
// Once a canvas is drawn it saves a screenshot to OUT.png and prints "shot BOXES" (the canvases'
// boxes, JSON) every few seconds
// until a line "done" comes on stdin (the caller has seen what it waited for) or 120 s pass;
// then it opens the data source's Problems tab and prints one JSON line: the page's errors
// (script errors, console errors, failed requests), the Problems tab's text, the canvases' boxes.
import readline from "node:readline";
import puppeteer from "puppeteer-core";

const [url, out, canvasWait = "90"] = process.argv.slice(2); // seconds to wait for a first canvas
const lines = readline.createInterface({ input: process.stdin })[Symbol.asyncIterator]();
const browser = await puppeteer.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--window-size=1600,1000"],
});
const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));
const page = await browser.newPage();
await page.setViewport({ width: 1600, height: 1000 });
const errors = [];
page.on("pageerror", (error) => errors.push(`pageerror: ${error.message}`));
page.on("console", (msg) => { if (msg.type() === "error") errors.push(`console: ${msg.text()}`); });
page.on("response", (r) => { if (r.status() >= 400) errors.push(`HTTP ${r.status()}: ${r.url()}`); });
await page.goto(url, { waitUntil: "load", timeout: 120000 });
let drawn = true;
try {
  await page.waitForSelector("canvas", { timeout: Number(canvasWait) * 1000 });
} catch (error) {
  drawn = false;
  errors.push(`no canvas: ${error.message}`);
}
const end = Date.now() + 120000;
while (drawn && Date.now() < end) {
  await sleep(3000);
  await page.screenshot({ path: out });
  const boxes = await page.evaluate(() => [...document.querySelectorAll("canvas")].map((c) => {
    const r = c.getBoundingClientRect();
    return { x: r.x, y: r.y, width: r.width, height: r.height };
  }));
  console.log(`shot ${JSON.stringify(boxes)}`);
  const answer = await lines.next();
  if (answer.done || answer.value.trim() === "done") break;
}
if (!drawn) await page.screenshot({ path: out });
const report = await page.evaluate(() => ({
  title: document.title,
  canvases: [...document.querySelectorAll("canvas")].map((c) => {
    const r = c.getBoundingClientRect();
    return { x: r.x, y: r.y, width: r.width, height: r.height };
  }),
}));
const tab = await page.$("xpath/.//button[@role='tab'][normalize-space(.)='Problems']");
let problems = "no Problems tab";
if (tab) {
  await tab.click();
  await sleep(1000);
  problems = await tab.evaluate((t) => { // the sidebar that holds the tab, from the tab list down
    let box = t;
    while (box && !box.innerText.includes("START TIME")) box = box.parentElement;
    const text = box ? box.innerText : "";
    return text.slice(text.lastIndexOf("Problems") + "Problems".length).trim();
  });
}
console.log(JSON.stringify({ errors, problems, ...report }));
await browser.close();
process.exit(0);
