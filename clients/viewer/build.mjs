// Bundles src/ into one self-contained page: node build.mjs SRC_DIR OUT_DIR
// (run by build.sh, which has installed the pinned npm packages into OUT_DIR/node_modules).
import { createRequire } from 'node:module';
import fs from 'node:fs';
import path from 'node:path';

const [srcDir, outDir] = process.argv.slice(2);
const fail = (msg) => {
  console.error(`clients/viewer/build: ${msg}`);
  process.exit(1);
};
if (!srcDir || !outDir) fail('usage: node build.mjs SRC_DIR OUT_DIR');

const require = createRequire(path.join(outDir, 'package.json'));
let esbuild;
try {
  esbuild = require('esbuild');
} catch (e) {
  fail(`cannot load esbuild from ${outDir}/node_modules (${e.message})`);
}

const PLACEHOLDER_TOKEN = '__FINGERSYNTH_SCENE__';
const PLACEHOLDER_LINE = `<script type="application/json" id="fingersynth-scene">${PLACEHOLDER_TOKEN}</script>`;
const MAX_BYTES = 1.5 * 1024 * 1024;

let js;
let css;
try {
  const bundle = await esbuild.build({
    entryPoints: [path.join(srcDir, 'main.js')],
    bundle: true,
    minify: true,
    format: 'iife',
    target: ['es2020'],
    platform: 'browser',
    write: false,
    nodePaths: [path.join(outDir, 'node_modules')],
    legalComments: 'eof',
    logLevel: 'silent',
  });
  js = bundle.outputFiles[0].text;
  const style = await esbuild.transform(fs.readFileSync(path.join(srcDir, 'style.css'), 'utf8'), { loader: 'css', minify: true, logLevel: 'silent' });
  css = style.code;
} catch (e) {
  const msgs = (e.errors || []).map((m) => `${m.location ? `${m.location.file}:${m.location.line}: ` : ''}${m.text}`);
  fail(`esbuild failed:\n${msgs.length ? msgs.join('\n') : e.message}`);
}

// Inline text must not close its element early or open an HTML comment.
if (/<\/script/i.test(js) || js.includes('<!--')) fail('the bundle contains "</script" or "<!--"; it cannot be inlined');
if (/<\/style/i.test(css)) fail('the stylesheet contains "</style"');
if (js.includes(PLACEHOLDER_TOKEN) || css.includes(PLACEHOLDER_TOKEN)) fail(`the bundle or stylesheet contains ${PLACEHOLDER_TOKEN}; it must appear only in the placeholder line`);

let html = fs.readFileSync(path.join(srcDir, 'page.html'), 'utf8');
const inline = (marker, text) => {
  const parts = html.split(marker);
  if (parts.length !== 2) fail(`src/page.html must contain ${marker} exactly once`);
  html = parts[0] + text.trim() + parts[1];
};
inline('/* @FINGERSYNTH_STYLE@ */', css);
inline('/* @FINGERSYNTH_BUNDLE@ */', js);

const count = (s, sub) => s.split(sub).length - 1;
if (count(html, PLACEHOLDER_LINE) !== 1) fail(`the page must contain the placeholder line exactly once: ${PLACEHOLDER_LINE}`);
if (count(html, PLACEHOLDER_TOKEN) !== 1) fail(`the page must contain ${PLACEHOLDER_TOKEN} exactly once`);
if (!html.split('\n').some((l) => l.trim() === PLACEHOLDER_LINE)) fail('the placeholder must be alone on its line');
if (/\b(src|href)\s*=\s*["']?(https?:)?\/\//i.test(html)) fail('the page references a network resource');
const bytes = Buffer.byteLength(html, 'utf8');
if (bytes > MAX_BYTES) fail(`the page is ${bytes} bytes, more than the ${MAX_BYTES} allowed`);

const out = path.join(outDir, 'fingersynth-viewer.html');
let old = null;
try {
  old = fs.readFileSync(out, 'utf8');
} catch {}
if (old !== html) {
  const tmp = `${out}.tmp${process.pid}`;
  fs.writeFileSync(tmp, html);
  fs.renameSync(tmp, out);
}
