#!/usr/bin/env node
// Validate glTF 2.0 assets (.glb / .gltf) with the Khronos glTF validator
// (npm package gltf-validator, pinned in package.json).
//
//   node validate.mjs [--max-warnings N] [--allow-empty] [--verbose] FILE_OR_DIR...
//
// Exit codes: 0 every file has 0 errors (and, with --max-warnings N, no file
// has more than N warnings); 1 some file failed; 2 bad usage, missing path,
// or no .glb/.gltf file found (unless --allow-empty).

import fs from 'node:fs';
import path from 'node:path';
import validator from 'gltf-validator';

const USAGE = `usage: node validate.mjs [options] FILE_OR_DIR...

Validates every .glb / .gltf file given; directories are searched
recursively for *.glb and *.gltf. External resources (.bin buffers,
images) are read from files next to the asset.

options:
  --max-warnings N   also fail a file that has more than N warnings
  --allow-empty      exit 0 (with a message) when no .glb/.gltf file is found
  --verbose          also list each warning, info and hint
  -h, --help         show this help

exit codes: 0 all files have 0 errors, 1 some file failed,
            2 bad usage or no .glb/.gltf file found`;

const SEVERITY = ['error', 'warning', 'info', 'hint'];
const ASSET_EXT = new Set(['.glb', '.gltf']);

function usageError(msg) {
  console.error(`validate.mjs: ${msg}`);
  console.error(`run 'node validate.mjs --help' for usage`);
  process.exit(2);
}

function parseArgs(argv) {
  const opts = { maxWarnings: null, allowEmpty: false, verbose: false, paths: [] };
  let onlyPaths = false;
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (onlyPaths || !a.startsWith('-') || a === '-') {
      opts.paths.push(a);
    } else if (a === '--') {
      onlyPaths = true;
    } else if (a === '-h' || a === '--help') {
      console.log(USAGE);
      process.exit(0);
    } else if (a === '--allow-empty') {
      opts.allowEmpty = true;
    } else if (a === '--verbose') {
      opts.verbose = true;
    } else if (a === '--max-warnings' || a.startsWith('--max-warnings=')) {
      let v;
      if (a === '--max-warnings') {
        if (i + 1 >= argv.length) usageError('--max-warnings needs a value');
        v = argv[++i];
      } else {
        v = a.slice('--max-warnings='.length);
      }
      if (!/^\d+$/.test(v)) usageError(`--max-warnings needs a non-negative integer, got '${v}'`);
      opts.maxWarnings = Number(v);
    } else {
      usageError(`unknown option '${a}'`);
    }
  }
  if (opts.paths.length === 0) usageError('no FILE_OR_DIR given');
  return opts;
}

function isAsset(p) {
  return ASSET_EXT.has(path.extname(p).toLowerCase());
}

// Recursively collect assets under dir, sorted for stable output.
// Symlinked directories are not followed (avoids loops).
function walk(dir, out) {
  const entries = fs.readdirSync(dir, { withFileTypes: true })
    .sort((x, y) => (x.name < y.name ? -1 : x.name > y.name ? 1 : 0));
  for (const e of entries) {
    const p = path.join(dir, e.name);
    if (e.isDirectory()) {
      if (e.name === 'node_modules' || e.name === '.git') continue;
      walk(p, out);
    } else if (isAsset(p)) {
      let st;
      try { st = fs.statSync(p); } catch { continue; } // dangling symlink
      if (st.isFile()) out.push(p);
    }
  }
}

function collect(paths) {
  const files = [];
  for (const p of paths) {
    let st;
    try {
      st = fs.statSync(p);
    } catch (err) {
      usageError(`cannot access '${p}': ${err.code || err.message}`);
    }
    if (st.isDirectory()) {
      walk(p, files);
    } else if (isAsset(p)) {
      files.push(p);
    } else {
      usageError(`'${p}' is not a .glb or .gltf file`);
    }
  }
  return [...new Set(files)];
}

function externalResourceFunction(assetPath) {
  const baseDir = path.dirname(path.resolve(assetPath));
  return (uri) => {
    // data: URIs are decoded by the validator itself; only relative file
    // URIs (e.g. "Model.bin", "textures/a%20b.png") are resolved here.
    if (/^[a-z][a-z0-9+.-]*:/i.test(uri) || uri.startsWith('/')) {
      return Promise.reject(`not a relative file URI: ${uri}`);
    }
    let rel;
    try {
      rel = decodeURIComponent(uri);
    } catch {
      return Promise.reject(`malformed URI: ${uri}`);
    }
    const file = path.resolve(baseDir, rel);
    return fs.promises.readFile(file).then(
      (buf) => new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength),
      (err) => Promise.reject(`cannot read ${file}: ${err.code || err.message}`),
    );
  };
}

function location(m) {
  if (m.pointer === '') return '(root)';
  if (m.pointer !== undefined) return m.pointer;
  if (m.offset !== undefined) return `@${m.offset}`;
  return '-';
}

async function validateFile(file, opts) {
  let bytes;
  try {
    const buf = fs.readFileSync(file);
    bytes = new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength);
  } catch (err) {
    console.log(`${file}: cannot read: ${err.code || err.message}`);
    return false;
  }
  let report;
  try {
    report = await validator.validateBytes(bytes, {
      uri: path.basename(file),
      format: path.extname(file).toLowerCase() === '.glb' ? 'glb' : 'gltf',
      maxIssues: 0, // unlimited, so the counts are exact
      writeTimestamp: false,
      externalResourceFunction: externalResourceFunction(file),
    });
  } catch (err) {
    // Rejection: invalid arguments or format not detectable.
    console.log(`${file}: validator failed: ${err}`);
    return false;
  }
  const is = report.issues;
  console.log(`${file}: ${is.numErrors} errors, ${is.numWarnings} warnings, ${is.numInfos} infos`);
  for (const m of is.messages) {
    if (m.severity === 0 || opts.verbose) {
      const msg = String(m.message).replace(/\s*\n\s*/g, ' ').trim(); // keep one line per issue
      console.log(`  ${SEVERITY[m.severity] ?? m.severity} ${m.code} ${location(m)}: ${msg}`);
    }
  }
  if (is.truncated) console.log('  (validator output truncated)');
  let ok = is.numErrors === 0;
  if (opts.maxWarnings !== null && is.numWarnings > opts.maxWarnings) {
    console.log(`  more than ${opts.maxWarnings} warnings (--max-warnings)`);
    ok = false;
  }
  return ok;
}

async function main() {
  const opts = parseArgs(process.argv.slice(2));
  const files = collect(opts.paths);
  if (files.length === 0) {
    const where = opts.paths.join(' ');
    if (opts.allowEmpty) {
      console.log(`no .glb or .gltf files found in: ${where} (--allow-empty: ok)`);
      return 0;
    }
    console.error(`validate.mjs: no .glb or .gltf files found in: ${where}`);
    return 2;
  }
  let failed = 0;
  for (const f of files) {
    if (!(await validateFile(f, opts))) failed++;
  }
  console.log(`${files.length} file(s) validated, ${failed} failed (gltf-validator ${validator.version()})`);
  return failed === 0 ? 0 : 1;
}

main().then(
  (code) => { process.exitCode = code; },
  (err) => { console.error(`validate.mjs: ${err && err.stack ? err.stack : err}`); process.exitCode = 2; },
);
