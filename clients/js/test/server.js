// A `shapeshift serve` process on 127.0.0.1 for the tests: the binary is
// $SHAPESHIFT_BIN, else the release build of this checkout.

import { spawn, execFileSync } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
export const BIN = process.env.SHAPESHIFT_BIN || resolve(here, '../../../target/release/shapeshift');

/// Starts a server with `args`; resolves once it prints where it listens.
export async function startServer(args = []) {
  const dir = mkdtempSync(join(tmpdir(), 'shapeshift-js-'));
  const proc = spawn(BIN, ['serve', '--addr', '127.0.0.1:0', '--no-demo', '--data-dir', join(dir, 'data'), ...args], {
    stdio: ['ignore', 'pipe', 'pipe'],
    env: { ...process.env, SHAPESHIFT_TOKEN: '' },
  });
  let log = '';
  proc.stderr.on('data', (d) => (log = (log + d).slice(-20000)));
  const base = await new Promise((ok, fail) => {
    let out = '';
    const timer = setTimeout(() => fail(new Error(`the server did not start:\n${log}`)), 60000);
    proc.stdout.on('data', (d) => {
      out += d;
      const m = /listening on (\S+)/.exec(out);
      if (m) {
        clearTimeout(timer);
        ok(m[1]);
      }
    });
    proc.on('exit', (code) => fail(new Error(`the server exited (${code}):\n${log}`)));
  });
  return {
    base,
    pid: proc.pid,
    dir,
    log: () => log,
    async stop() {
      proc.kill('SIGTERM');
      await new Promise((ok) => (proc.exitCode !== null ? ok() : proc.on('exit', ok)));
      rmSync(dir, { recursive: true, force: true });
    },
  };
}

/// The synthetic biped's three poses (glb), written by `shapeshift demo`.
export function demoPoses() {
  const dir = mkdtempSync(join(tmpdir(), 'shapeshift-poses-'));
  execFileSync(BIN, ['demo', '--out-dir', dir], { stdio: 'ignore' });
  return [0, 1, 2].map((i) => join(dir, `pose-${i}.glb`));
}

/// CPU seconds the process has used (utime + stime).
export function cpuSeconds(pid) {
  const stat = readFileSync(`/proc/${pid}/stat`, 'utf8');
  const fields = stat.slice(stat.lastIndexOf(')') + 2).split(' ');
  return (Number(fields[11]) + Number(fields[12])) / 100;
}

export const sleep = (ms) => new Promise((ok) => setTimeout(ok, ms));
