// Uploads pose files, waits for the parts, streams 24 in-betweens of poses 0 → 1 and
// prints each frame's bounding box; then a blend and a job whose result is listed.
//
//   (Node ≥ 22.6: node --experimental-strip-types; or tsx) examples/inbetweens.ts http://127.0.0.1:8080 pose-0.glb pose-1.glb pose-2.glb

import { Client, ShapeshiftError, type Frame, type Session } from 'shapeshift-client';

function bounds(f: Frame): string {
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < f.positions.length; i++) {
    lo[i % 3] = Math.min(lo[i % 3], f.positions[i]);
    hi[i % 3] = Math.max(hi[i % 3], f.positions[i]);
  }
  return `${lo.map((v) => v.toFixed(3))} … ${hi.map((v) => v.toFixed(3))}`;
}

async function main(url: string, files: string[]): Promise<void> {
  const client = new Client(url, { token: process.env.SHAPESHIFT_TOKEN });
  const session: Session = await client.upload(files, { method: 'mms', levels: 5 }, {
    wait: true,
    onProgress: (s) => console.error(`${s.status} ${s.progress.stage} ${Math.round(100 * s.progress.fraction)} %`),
  });
  console.log(`session ${session.id}: ${session.stats.components} parts`);

  const abort = new AbortController();
  for await (const f of client.frames(session.id, { from: 0, to: 1, count: 24, refine: 4, signal: abort.signal })) {
    console.log(`frame ${f.index} δ=${f.delta.toFixed(3)}: ${bounds(f)}`);
  }
  const poses = session.stats.poses;
  for await (const f of client.blend(session.id, { weights: Array.from({ length: poses }, () => 1 / poses) })) {
    console.log(`blend: ${bounds(f)}`);
  }

  for await (const f of client.keyframes(session.id, { keys: [0, 1, 2, 0], count: 13 })) {
    console.log(`key frame ${f.index} (segment ${f.segment}): ${bounds(f)}`);
  }

  const job = await client.submitJob({ session: session.id, requests: [{ type: 'frames', from: 0, to: 1, count: 8 }] });
  await client.waitJob(job.id, { onProgress: (j) => console.error(`job ${j.status} ${j.progress.frames_done}/${j.progress.frames_total}`) });
  for await (const entry of client.jobResult(job.id)) console.log(`${entry.name}: ${entry.size} bytes`);
}

main(process.argv[2] ?? 'http://127.0.0.1:8080', process.argv.slice(3)).catch((e: unknown) => {
  if (e instanceof ShapeshiftError) console.error(`${e.status} ${e.code}: ${e.message} (request ${e.requestId})`);
  else console.error(e);
  process.exit(1);
});
