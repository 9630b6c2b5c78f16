// The client's types. Request and answer shapes come from schema.d.ts, generated from
// api/openapi.yaml by openapi-typescript (`npm run types`; CI fails when it differs).

import type { components, paths } from './schema.js';

type Schemas = components['schemas'];
export type Session = Schemas['Session'];
export type Job = Schemas['Job'];
export type Mesh = Schemas['Mesh'];
export type Components = Schemas['Components'];

type Query<P extends keyof paths, M extends 'get'> = NonNullable<paths[P][M] extends { parameters: { query?: infer Q } } ? Q : never>;
type JsonBody<P extends keyof paths> = paths[P] extends { post: { requestBody?: { content: { 'application/json': infer B } } } } ? B : never;

/// Session options of an upload (as POST /v1/sessions takes them).
export type UploadOptions = NonNullable<paths['/v1/sessions']['post']['parameters']['query']>;
export type FramesQuery = Query<'/v1/sessions/{id}/frames', 'get'>;
export type BlendBody = JsonBody<'/v1/sessions/{id}/blend'>;
export type AnimationBody = JsonBody<'/v1/sessions/{id}/animation'>;
export type RigQuery = Query<'/v1/sessions/{id}/rig', 'get'>;
export type JobSubmission = JsonBody<'/v1/jobs'>;
export type JobRequest = JobSubmission['requests'][number];
export type FrameFormat = NonNullable<FramesQuery['format']>;

/// One frame: its index in the request, δ (0 for blends), and `3 × V` coordinates.
export interface Frame {
  index: number;
  delta: number;
  positions: Float32Array;
}

/// What a call may carry beside its arguments.
export interface Call {
  signal?: AbortSignal;
  /// The answer's head (and a whole body) within this time; a stream's reads each.
  timeoutMs?: number;
}

export interface WaitCall<T> extends Call {
  /// Called with the session or job at each poll.
  onProgress?: (value: T) => void;
  intervalMs?: number;
  /// Give up (`timeout`) after this long; default an hour.
  waitMs?: number;
}

export interface UploadCall extends WaitCall<Session> {
  /// Answer with the session once ready, not once accepted.
  wait?: boolean;
}

/// A pose file: a browser `File`/`Blob`, bytes (named by their kind: a glb or an OBJ),
/// bytes with a name, or (in Node) a path.
export type Input = Blob | Uint8Array | ArrayBuffer | { name: string; data: Uint8Array | ArrayBuffer } | string;

export type FramesOptions = Omit<FramesQuery, 'deltas' | 'format'> & Call & {
  deltas?: number[] | string;
  format?: Exclude<FrameFormat, 'glb'>;
};
/// A keyframe animation's frames: through the poses `keys`, `count` a segment.
export type KeyframesOptions = Omit<FramesOptions, 'from' | 'to' | 'deltas' | 'count'> & { keys: number[]; count: number };
export interface KeyFrame extends Frame {
  /// The segment (keys[segment] → keys[segment + 1]) the frame is in.
  segment: number;
}
export type FramesBytesOptions = Omit<FramesQuery, 'deltas'> & Call & { deltas?: number[] | string };
export type BlendOptions = Omit<BlendBody, 'format'> & Call & { format?: Exclude<FrameFormat, 'glb'> };
export type BlendBytesOptions = BlendBody & Call;
export type AnimationOptions = AnimationBody & Call;
export type RigOptions = Omit<RigQuery, 'keys'> & Call & { keys: number[] };

/// A job over a session or input URLs, or one that brings its poses (`poses`, with
/// session `options`: sent as multipart).
export type JobOptions =
  | JobSubmission
  | (Omit<JobSubmission, 'session' | 'inputs'> & { poses: Input | Input[]; options?: UploadOptions });

/// One file of a job's result tar (`manifest.json`, `000-frames.f32`, …).
export interface TarEntry {
  name: string;
  size: number;
  data: Uint8Array;
}

export interface ClientOptions {
  token?: string | null;
  timeoutMs?: number;
  /// After a 401: resolves to a new token, and the request is sent once more.
  onUnauthorized?: () => Promise<string>;
  fetch?: typeof fetch;
}

/// A failed request: `status` 0 when no answer came (`network`, `timeout`) or for a
/// session or job that failed (`session_failed`, `job_failed`).
export class ShapeshiftError extends Error {
  constructor(status: number, code: string, message: string, requestId?: string | null);
  readonly status: number;
  readonly code: string;
  readonly requestId: string | null;
}

export class Client {
  constructor(baseUrl: string | URL, options?: ClientOptions);
  readonly baseUrl: URL;
  token: string | null;
  /// Requests whose answer is still being read, and requests sent.
  readonly inflight: number;
  readonly sent: number;

  sessions(call?: Call): Promise<Session[]>;
  session(id: string, call?: Call): Promise<Session>;
  deleteSession(id: string, call?: Call): Promise<void>;
  upload(inputs: Input | Input[], options?: UploadOptions, call?: UploadCall): Promise<Session>;
  waitReady(id: string, call?: WaitCall<Session>): Promise<Session>;
  mesh(id: string, call?: Call): Promise<Mesh>;
  components(id: string, call?: Call): Promise<Components>;
  componentsGlb(id: string, call?: Call): Promise<Uint8Array>;

  frames(id: string, query: FramesOptions): AsyncGenerator<Frame, void, undefined>;
  framesBytes(id: string, query: FramesBytesOptions): Promise<Uint8Array>;
  keyframes(id: string, query: KeyframesOptions): AsyncGenerator<KeyFrame, void, undefined>;
  blend(id: string, body: BlendOptions): AsyncGenerator<Frame, void, undefined>;
  blendBytes(id: string, body: BlendBytesOptions): Promise<Uint8Array>;
  animation(id: string, body: AnimationOptions): Promise<Uint8Array>;
  rig(id: string, query: RigOptions): Promise<Uint8Array>;

  submitJob(job: JobOptions, call?: Call): Promise<Job>;
  job(id: string, call?: Call): Promise<Job>;
  jobs(call?: Call): Promise<Job[]>;
  deleteJob(id: string, call?: Call): Promise<void>;
  waitJob(id: string, call?: WaitCall<Job>): Promise<Job>;
  jobResult(id: string, call?: Call): AsyncGenerator<TarEntry, void, undefined>;

  json<T = unknown>(path: string, call?: RequestCall): Promise<T>;
  bytes(path: string, call?: RequestCall): Promise<Uint8Array>;
}

export interface RequestCall extends Call {
  method?: string;
  body?: BodyInit;
  headers?: Record<string, string>;
}

/// Whether an `X-Shapeshift-Signature` header signs the body with the secret.
export function verifyCallback(body: string | Uint8Array, header: string | null | undefined, secret: string): Promise<boolean>;

/// The frames of one whole f32 body.
export function parseFrames(bytes: Uint8Array | ArrayBuffer): Frame[];
