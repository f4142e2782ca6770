#!/usr/bin/env node
// Opens pages in one headless Chromium over the DevTools protocol (--remote-debugging-pipe, no
// npm packages needed), for each waits until document.title starts with "ok" or "error" (the
// viewer's ?selftest mode), saves a screenshot, and fails on console errors or exceptions.
//   node cdp.js [--timeout S] [--size WxH] URL SCREENSHOT.png [URL SCREENSHOT.png ...]
// Prints "title: <title>" per page and each console message; exit 0 only when every title
// starts with "ok" and no page logged an error. The whole run is bounded by --timeout (40 s).
'use strict';
const { spawn } = require('child_process');
const fs = require('fs');
const os = require('os');
const path = require('path');

const argv = process.argv.slice(2);
let timeoutMs = 40000;
let [width, height] = [1280, 720];
const pages = [];
for (let i = 0; i < argv.length; ++i) {
  if (argv[i] === '--timeout') timeoutMs = 1000 * Number(argv[++i]);
  else if (argv[i] === '--size') [width, height] = argv[++i].split('x').map(Number);
  else pages.push(argv[i]);
}
if (pages.length === 0 || pages.length % 2 !== 0 || !(timeoutMs > 0) || !(width > 0 && height > 0)) {
  console.error('usage: node cdp.js [--timeout S] [--size WxH] URL SCREENSHOT.png [URL SCREENSHOT.png ...]');
  process.exit(2);
}
const chromium = process.env.CHROMIUM || '/usr/bin/chromium';
const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'ap-viewer-chromium-'));

const proc = spawn(
  chromium,
  [
    '--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader', '--disable-quic',
    '--no-first-run', '--disable-background-networking', '--disable-component-update',
    '--disable-sync', '--disable-extensions', '--mute-audio', `--user-data-dir=${profile}`,
    `--window-size=${width},${height}`, '--remote-debugging-pipe',
    // More flags from the environment (the WebXR test: --ignore-certificate-errors for serve's
    // self-signed certificate).
    ...(process.env.CHROMIUM_EXTRA_FLAGS || '').split(' ').filter(Boolean), 'about:blank',
  ],
  { stdio: ['ignore', 'ignore', 'pipe', 'pipe', 'pipe'] },
);
let stderr = '';
proc.stderr.on('data', (d) => (stderr += d));

let nextId = 1;
const pending = new Map();
const problems = [];
const messages = [];
let buffered = Buffer.alloc(0);

function send(method, params = {}, sessionId) {
  const id = nextId++;
  const msg = { id, method, params };
  if (sessionId) msg.sessionId = sessionId;
  proc.stdio[3].write(JSON.stringify(msg) + '\0');
  return new Promise((resolve, reject) => pending.set(id, { resolve, reject, method }));
}

function onMessage(msg) {
  if (msg.id && pending.has(msg.id)) {
    const p = pending.get(msg.id);
    pending.delete(msg.id);
    if (msg.error) p.reject(new Error(p.method + ': ' + msg.error.message));
    else p.resolve(msg.result);
    return;
  }
  const params = msg.params || {};
  if (msg.method === 'Runtime.consoleAPICalled') {
    const text = (params.args || []).map((a) => (a.value !== undefined ? a.value : a.description)).join(' ');
    messages.push(`console.${params.type}: ${text}`);
    if (params.type === 'error' || params.type === 'assert') problems.push(`console.${params.type}: ${text}`);
  } else if (msg.method === 'Runtime.exceptionThrown') {
    const d = params.exceptionDetails || {};
    problems.push('exception: ' + ((d.exception && d.exception.description) || d.text));
  } else if (msg.method === 'Log.entryAdded') {
    const e = params.entry || {};
    messages.push(`log.${e.level}: ${e.text}`);
    if (e.level === 'error') problems.push(`log.error: ${e.text} ${e.url || ''}`);
  }
}

proc.stdio[4].on('data', (chunk) => {
  buffered = Buffer.concat([buffered, chunk]);
  let at;
  while ((at = buffered.indexOf(0)) >= 0) {
    const text = buffered.subarray(0, at).toString('utf8');
    buffered = buffered.subarray(at + 1);
    onMessage(JSON.parse(text));
  }
});

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
let finished = false;

function finish(code, why) {
  if (finished) return;
  finished = true;
  if (why) console.log(why);
  for (const m of messages) console.log('  ' + m);
  for (const p of problems) console.log('PROBLEM ' + p);
  try {
    proc.kill('SIGKILL');
  } catch (e) {}
  setTimeout(() => {
    fs.rmSync(profile, { recursive: true, force: true });
    process.exit(code);
  }, 200);
}

const timer = setTimeout(() => {
  finish(1, `timeout after ${timeoutMs / 1000} s` + (stderr ? '\nchromium stderr tail:\n' + stderr.slice(-2000) : ''));
}, timeoutMs);
proc.on('exit', (code) => {
  if (!finished) finish(1, `chromium exited early (${code})\n` + stderr.slice(-2000));
});

(async () => {
  const { targetId } = await send('Target.createTarget', { url: 'about:blank' });
  const { sessionId } = await send('Target.attachToTarget', { targetId, flatten: true });
  await send('Runtime.enable', {}, sessionId);
  await send('Log.enable', {}, sessionId);
  await send('Page.enable', {}, sessionId);
  await send('Emulation.setDeviceMetricsOverride', { width, height, deviceScaleFactor: 1, mobile: false }, sessionId);
  let ok = true;
  for (let i = 0; i < pages.length; i += 2) {
    const [url, shot] = [pages[i], pages[i + 1]];
    const before = problems.length;
    // Through about:blank, so the previous page's title cannot be taken for this one's.
    await send('Page.navigate', { url: 'about:blank' }, sessionId);
    for (;;) {
      const r = await send('Runtime.evaluate', { expression: 'location.href + " " + document.title', returnByValue: true }, sessionId);
      if (r.result.value === 'about:blank ') break;
      await sleep(50);
    }
    const t0 = Date.now();
    await send('Page.navigate', { url }, sessionId);
    let title = '';
    for (;;) {
      const r = await send('Runtime.evaluate', { expression: 'document.title', returnByValue: true }, sessionId);
      title = String(r.result.value || '');
      if (/^(ok|error)/.test(title)) break;
      await sleep(100);
    }
    const elapsed = (Date.now() - t0) / 1000;
    const png = await send('Page.captureScreenshot', { format: 'png' }, sessionId);
    fs.writeFileSync(shot, Buffer.from(png.data, 'base64'));
    console.log(`title: ${title}`);
    console.log(`  ${url}: ready in ${elapsed.toFixed(1)} s; screenshot ${shot}`);
    ok = ok && title.startsWith('ok') && problems.length === before;
  }
  clearTimeout(timer);
  finish(ok ? 0 : 1);
})().catch((e) => finish(1, 'cdp: ' + e.message));
