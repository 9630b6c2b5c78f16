openapi: 3.1.0
info:
  title: shapeshift
  version: 0.1.0
  summary: Articulated shape interpolation by multiresolution mean shift clustering.
  description: |
    Upload several poses of one mesh (same connectivity) or one glTF with morph targets
    or a skinned animation; the service finds the near-rigid components and their
    hierarchy (extraction, asynchronous) and then answers frame queries: in-betweens of
    any two poses, blends of several, keyframe animations.

    Errors are always JSON `{"error": {"code", "message"}}`. With a token configured
    (`--token` / `SHAPESHIFT_TOKEN`) every route but `/healthz`, `/readyz` and the web
    viewer's page (`/`, `/viewer/…`) needs `Authorization: Bearer <token>` (else 401). Any route may answer 503 `timeout` when
    the response head takes longer than `--request-timeout`, and 413 when a body is over
    `--max-upload-mb`. A malformed id in a path is 400 `bad_id`. Every response carries
    `X-Shapeshift-Replica`, the name of the replica that answered (as in `/healthz`),
    and `X-Request-Id`, the id the server's log gives the request.

    Frame formats (`format`):
    - `f32`: per frame, little-endian `[u32 index][f32 δ][u32 vertex count][count×3 f32]`,
      vertices in the uploaded order. δ is 0 for blends.
    - `ndjson`: one JSON object per line, `{"index", "delta", "positions": [x0, y0, z0, x1, …]}`.
    - `glb`: one self-contained glb per frame, back to back (each glb header carries its
      length). Every glb (frames, blends, animations, job outputs) is the uploaded asset
      written back: from a glTF, its nodes, other meshes, materials, textures, images,
      samplers, cameras, extensions, extras and names pass through and the deformed
      mesh's primitives keep their attributes (TEXCOORD_n, COLOR_n, indices) with
      POSITION, NORMAL and TANGENT recomputed; its skin and morph targets are dropped
      (the frames replace them). From an OBJ with `vt`, one vertex per distinct
      (vertex, vt) corner with TEXCOORD_0.
    Several frames are streamed (chunked) as they are solved, in order: the first alone,
    then frames between two poses up to eight at a time (solved together, each the same
    bytes as the frame asked alone), blends one at a time. While frames are sent, the
    next runs are already solving (as many as the server has solver threads), so a slow
    reader holds at most those runs and a four-chunk buffer. A single frame is answered
    whole, with its Content-Length. Both carry `X-Frame-Count` and `X-Vertex-Count`.

    Limits (each a `serve` flag; defaults in brackets). Every request and upload is sized
    before the work it asks for starts; over a limit the answer is 413 `too_large`, and
    its message names the flag:
    - `--max-upload-mb` [256]: a request body.
    - `--max-poses` [256]: poses of one upload (files, morph targets + base, or
      animation samples); `--max-pose-vertices` [16,000,000]: poses × vertices (all of
      a glTF's morph targets count); `--max-polygon` [256]: corners of one OBJ face.
      More than 4 triangles per used vertex is not a surface: 422.
    - `--max-frames` [100,000]: frames (or weight vectors) of one request.
    - `--max-keys` [1,000]: keys of one animation; `--max-animation-mb` [256]: one
      animation glb (it is built whole: frames × vertices × 24 bytes), 2 to 2,000 frames.
    - `--max-job-mb` [4,096]: the outputs of one job in the store.
    - `--extract-timeout` [600 s]: an extraction that runs longer fails with the reason.
    - `--max-request-work` [80, millions of vertex-solves]: the work of one frames,
      blend, animation or rig request, priced before it starts: a frame of V welded
      vertices is V, a refinement of n steps V × (25 + 3n) (a pair's frames between
      its end poses share the δ grid's nodes: each node not yet kept is one refinement;
      a frame outside [0, 1] is one of its own), a rig 3 V a sample (the poses and
      three in-betweens of each). About 0.4 µs a vertex-solve on one core: the default
      is ~30 s of one core's work. `--max-job-work` [25,000]: all the requests of one job.
    - `--max-client-work` [160]: long work (over 250,000 vertex-solves) one client
      (peer address) may have running at once; over it, 429 `queue_full` with
      `Retry-After` until one ends. Short queries are never booked.
    - `--max-parts` [600]: parts of one multipart upload. A multipart body refused for
      this or for a bad part is read on (up to 2 s) before the answer, so a client
      still sending it reads the error rather than a broken connection.
    - `--max-fetches` [4]: input URLs fetched at once (the others wait); bodies are
      written to disk as they arrive.

    Work that nobody waits for stops within one step of it (a refinement step, a
    frame, a stage of a rig's fit): a client that disconnects, a request past
    `--request-timeout`, a DELETE of its session or job. Short requests are solved on
    their own pool, ahead of long ones (those run at the lowest CPU priority).

    Connections: `--header-timeout` [10 s] to send a complete request head (from the
    connection's opening, or the first byte of a later request); `--keep-alive-timeout`
    [75 s] between requests; `--idle-timeout` [120 s] without a byte either way during
    a request; `--max-connections` [1,024, kept below the descriptor limit]: beyond it
    a few more connections are answered on `/healthz` and `/readyz` only, anything
    else 503 `too_many_connections` (past those, a new connection replaces the oldest
    of them that has sent nothing yet). After SIGTERM open requests have
    `--shutdown-timeout` [20 s], then are cut; a running job releases its lease at once.
    - δ from −1 to 2 (0 and 1 are the end poses; outside [0, 1] the motion is
      extrapolated); blend weights, normalized to sum 1, each from −1 to 2 (negative
      weights extrapolate away from a pose). Beyond: 400.
    - A request line over 64 KiB is 414 `uri_too_long`, over 100 header fields or
      over 64 KiB of them 431 `headers_too_large`, both JSON like every error.

    Integers in JSON bodies may be written with a zero fraction (`68.0` is `68`), as
    JSON Schema counts them. `null` is no value anywhere in a request body (422): an
    optional field is left out for its default.
servers:
  - url: http://127.0.0.1:8080
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
  parameters:
    id:
      name: id
      in: path
      required: true
      description: Session id, 32 lowercase hexadecimal digits (else 400).
      schema: {type: string, pattern: '^[0-9a-f]{32}$'}
  schemas:
    Error:
      type: object
      required: [error]
      additionalProperties: false
      properties:
        error:
          type: object
          required: [code, message]
          additionalProperties: false
          properties:
            code: {type: string, examples: [not_found, bad_input, not_ready, queue_full]}
            message: {type: string}
    Session:
      type: object
      required: [id, status, error, progress, stats, timings_ms, inputs, warnings, options, created_ms, last_used_ms, expires_ms, requeued, cached, memory_bytes]
      additionalProperties: false
      properties:
        id: {type: string, pattern: '^[0-9a-f]{32}$'}
        status: {type: string, enum: [queued, extracting, ready, failed]}
        error: {type: [string, 'null'], description: Why a failed session failed.}
        progress:
          type: object
          required: [stage, fraction]
          additionalProperties: false
          properties:
            stage: {type: string}
            fraction: {type: number, minimum: 0, maximum: 1}
        stats:
          type: object
          required: [poses, vertices, triangles, uploaded_vertices, components]
          additionalProperties: false
          properties:
            poses: {type: integer}
            vertices: {type: integer, description: Welded vertices.}
            triangles: {type: integer, description: Welded triangles.}
            uploaded_vertices: {type: integer, description: Vertices of every frame.}
            components: {type: [integer, 'null']}
        timings_ms: {type: object, additionalProperties: {type: number}}
        inputs: {type: array, items: {type: string}, description: The uploaded file names.}
        warnings: {type: array, items: {type: string}, description: 'What the upload holds that may not be meant, e.g. a pose that repeats another exactly.'}
        options:
          type: object
          required: [import, extract]
          additionalProperties: false
          properties:
            import: {type: object, description: The import options (reference pose, mesh, animation times).}
            extract: {type: object, description: 'The extraction parameters (method, levels, ε, …).'}
        created_ms: {type: integer, description: Unix time, milliseconds.}
        last_used_ms: {type: integer}
        expires_ms: {type: integer, description: When the session expires unless used again.}
        requeued: {type: integer, description: 'Extractions restarted: after a server restart, or taken over from a replica whose claim on it went stale.'}
        cached: {type: boolean, description: Whether the prepared session is in memory.}
        memory_bytes: {type: [integer, 'null'], description: Bytes the prepared session holds.}
    Components:
      type: object
      required: [components, triangles, labels, parents, roots, joint_centres, timings_ms]
      additionalProperties: false
      properties:
        components: {type: integer}
        triangles: {type: integer}
        labels: {type: array, items: {type: integer}, description: Component of each welded triangle.}
        parents: {type: array, items: {type: [integer, 'null']}}
        roots: {type: array, items: {type: integer}}
        joint_centres: {type: array, items: {type: array, items: {type: number}, minItems: 3, maxItems: 3}}
        timings_ms: {type: object, additionalProperties: {type: number}}
    Mesh:
      type: object
      required: [vertices, triangles, parts, poses, reference]
      additionalProperties: false
      properties:
        vertices: {type: integer, description: Vertices of every frame (the uploaded count).}
        triangles: {type: array, items: {type: array, items: {type: integer}, minItems: 3, maxItems: 3}, description: 'The uploaded triangles, as vertex indices into a frame.'}
        parts: {type: array, items: {type: [integer, 'null']}, description: 'Component of each uploaded triangle (`null` where welding collapsed it).'}
        poses: {type: array, items: {type: string}, description: Pose names in session order.}
        reference: {type: integer, description: The reference pose.}
    Job:
      type: object
      required: [id, session, status, error, progress, requests, outputs, attempts, runner, callback, created_ms, started_ms, finished_ms, result]
      additionalProperties: false
      properties:
        id: {type: string, pattern: '^[0-9a-f]{32}$'}
        session: {type: string, pattern: '^[0-9a-f]{32}$'}
        status: {type: string, enum: [queued, running, done, failed]}
        error: {type: [string, 'null']}
        progress:
          type: object
          required: [frames_done, frames_total, fraction]
          additionalProperties: false
          properties:
            frames_done: {type: integer}
            frames_total: {type: integer}
            fraction: {type: number}
        requests: {type: integer}
        outputs: {type: array, items: {type: string}}
        attempts: {type: integer, description: Runs started (more than 1 after a restart).}
        runner: {type: [string, 'null'], description: 'While the job runs, the replica running it: the holder of its lease (as in /healthz); null when it is not running.'}
        callback:
          type: [object, 'null']
          required: [url, attempts, status]
          additionalProperties: false
          properties:
            url: {type: string}
            attempts: {type: integer}
            status: {type: [integer, 'null'], description: The last answer's status (2xx = delivered).}
        created_ms: {type: integer}
        started_ms: {type: [integer, 'null']}
        finished_ms: {type: [integer, 'null']}
        result: {type: [string, 'null'], description: The result's path once done.}
  headers:
    RequestId:
      description: The request's id, as the server's log has it (every response carries it).
      schema: {type: string, pattern: '^[0-9a-f]{32}$'}
  responses:
    Error:
      description: An error. A 500 says "internal error" and the request id (every response carries it as `x-request-id`); the detail is in the server's log under that id.
      headers:
        x-request-id: {$ref: '#/components/headers/RequestId'}
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
security:
  - bearer: []
  - {}
paths:
  /:
    get:
      summary: The web viewer, a page for people (upload, parts, scrub δ, compare, blend).
      description: >-
        Served from the binary; it calls this API from the browser (asking for the token
        when the server has one). Its files are under `/viewer/`.
      security: []
      responses:
        '200': {description: The page., content: {text/html: {schema: {type: string}}}}
        '304': {description: Not modified (the `ETag` given in `If-None-Match`).}
  /viewer/{path}:
    get:
      summary: A file of the web viewer (its scripts and style, three.js).
      security: []
      parameters:
        - {name: path, in: path, required: true, description: 'The file, e.g. `app.js`, `vendor/three/three.module.js`.', schema: {type: string}}
      responses:
        '200':
          description: The file.
          content:
            text/javascript: {schema: {type: string}}
            text/css: {schema: {type: string}}
            text/plain: {schema: {type: string}}
            image/svg+xml: {schema: {type: string}}
        '304': {description: Not modified (the `ETag` given in `If-None-Match`).}
        '404': {$ref: '#/components/responses/Error'}
  /healthz:
    get:
      summary: Liveness, and this replica's name (the lease owner of the jobs it runs).
      security: []
      responses:
        '200': {description: Alive., content: {application/json: {schema: {type: object, required: [status, replica], additionalProperties: false, properties: {status: {const: ok}, replica: {type: string}}}}}}
  /readyz:
    get:
      summary: Readiness (the store accepts writes, not shutting down).
      security: []
      responses:
        '200': {description: Ready., content: {application/json: {schema: {type: object, required: [status], additionalProperties: false, properties: {status: {const: ready}}}}}}
        '503': {$ref: '#/components/responses/Error'}
  /metrics:
    get:
      summary: Prometheus text metrics.
      responses:
        '200': {description: 'Metrics, OpenMetrics text (Prometheus reads it).', content: {application/openmetrics-text: {schema: {type: string}}}}
  /v1/openapi.yaml:
    get:
      summary: This document.
      responses:
        '200': {description: OpenAPI 3.1., content: {application/yaml: {schema: {type: object, required: [openapi, paths]}}}}
  /v1/sessions:
    get:
      summary: The sessions this server knows.
      description: >-
        Those in the store when it started, those created or queried through it, and
        those other replicas on the same store are extracting. With one server: all.
      responses:
        '200':
          description: Sessions, oldest first.
          content:
            application/json:
              schema:
                type: object
                required: [sessions]
                additionalProperties: false
                properties:
                  sessions: {type: array, items: {$ref: '#/components/schemas/Session'}}
    post:
      summary: Create a session; extraction runs in the background.
      description: |
        Either multipart/form-data with `pose` parts (one file each, in order: .obj,
        .gltf, .glb), `buffer` parts for the external buffers of a .gltf (file name =
        the URI the glTF uses) and option fields; or one glTF/glb body
        (`model/gltf-binary`, `model/gltf+json`) with the options as query parameters,
        named by a `Content-Disposition` header's `filename` if sent (else `upload.glb`).
        The inputs are imported before the answer, so bad input is a 4xx at once.
      parameters:
        - {name: reference, in: query, schema: {type: integer, default: 0}}
        - {name: mesh, in: query, description: glTF mesh by name or index., schema: {type: string}}
        - {name: targets, in: query, description: Morph targets to use (comma separated)., schema: {type: string}}
        - {name: anim_times, in: query, description: 'Skinned glTF, sample times in seconds (comma separated). Absent, for one skinned glTF without morph targets: spread over the clip, one a second from its first key to its last (both ends, at least 2), or the clip''s own key times when there are fewer; at most --max-poses, evenly spaced.', schema: {type: string}}
        - {name: animation, in: query, description: 'Skinned glTF, the animation to sample, by name or index; default the first.', schema: {type: string}}
        - {name: method, in: query, schema: {type: string, enum: [mms, ms], default: mms}}
        - {name: levels, in: query, schema: {type: integer, default: 5}}
        - {name: coarsest, in: query, schema: {type: integer, default: 3000}}
        - {name: epsilon, in: query, schema: {type: number, default: 0.05}}
        - {name: core_radius, in: query, schema: {type: number, default: 1.0}}
        - {name: erosion, in: query, schema: {type: string, enum: [similarity, rigidity]}}
      requestBody:
        required: true
        content:
          multipart/form-data:
            schema:
              type: object
              description: >-
                At least one `pose` part or `url` field, not both (else 400). `url`
                fields need the server to allow their host (--allow-fetch; by default
                none is, and a URL is 422 `fetch_refused`).
              anyOf:
                - {required: [pose]}
                - {required: [url]}
              properties:
                pose: {type: array, items: {type: string, format: binary}}
                buffer: {type: array, items: {type: string, format: binary}}
                url:
                  type: array
                  items: {type: string}
                  description: |
                    Pose files by URL (instead of `pose` parts), fetched in order within
                    the size and time limits, only from hosts in --allow-fetch; hosts
                    allowed by name or pattern must resolve to public addresses (private,
                    loopback and link-local are refused, redirects included).
          model/gltf-binary:
            schema: {type: string, format: binary}
          model/gltf+json:
            schema: {type: string}
      responses:
        '202':
          description: Accepted; poll the session until `ready`.
          headers:
            Location: {schema: {type: string}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Session'}
        '400': {$ref: '#/components/responses/Error'}
        '401': {$ref: '#/components/responses/Error'}
        '413': {$ref: '#/components/responses/Error'}
        '415': {$ref: '#/components/responses/Error'}
        '422': {$ref: '#/components/responses/Error'}
        '429': {$ref: '#/components/responses/Error'}
  /v1/sessions/{id}:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      summary: Status, progress, stats and timings of a session.
      responses:
        '200': {description: The session., content: {application/json: {schema: {$ref: '#/components/schemas/Session'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
    delete:
      summary: Remove a session from memory and the store.
      description: >-
        Through any replica: the store's copy goes first (so a 404 afterwards means it is
        gone from the store too), and replicas on the same store drop their cached copy
        within a third of --job-lease.
      responses:
        '204': {description: Removed.}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
  /v1/sessions/{id}/components:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      summary: The near-rigid components and their hierarchy.
      parameters:
        - {name: format, in: query, schema: {type: string, enum: [json, glb], default: json}}
      responses:
        '200':
          description: Labels and hierarchy, or the reference pose coloured by component.
          content:
            application/json: {schema: {$ref: '#/components/schemas/Components'}}
            model/gltf-binary: {schema: {type: string, format: binary}}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
        '409': {$ref: '#/components/responses/Error'}
  /v1/sessions/{id}/mesh:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      summary: What a client needs to draw frames — the uploaded triangles and each one's component.
      responses:
        '200': {description: The mesh., content: {application/json: {schema: {$ref: '#/components/schemas/Mesh'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
        '409': {$ref: '#/components/responses/Error'}
  /v1/sessions/{id}/frames:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      summary: In-betweens of two poses, streamed as they are solved.
      parameters:
        - {name: from, in: query, required: true, description: A pose of the session (0-based)., schema: {type: integer, minimum: 0}}
        - {name: to, in: query, required: true, schema: {type: integer, minimum: 0}}
        - {name: deltas, in: query, description: 'δ values, comma separated, each from −1 to 2; exactly one of deltas or count (an empty value is an absent one).', schema: {type: string}}
        - {name: count, in: query, description: 'N frames at δ = k/(N−1); at most --max-frames.', schema: {type: integer, minimum: 1, maximum: 100000}}
        - {name: method, in: query, schema: {type: string, enum: [mms, linear, gradient], default: mms}}
        - {name: refine, in: query, description: 'Near-isometric refinement iterations after each frame''s solve (0: none, the default for every method). A frame between two poses (0 < δ < 1) takes the corrections of the refinement grid''s nodes δ = k/6 around it, each refined with this many iterations and kept by the session, so a pair''s first refined frames cost the most (docs/decisions.md, "Near-isometric refinement").', schema: {type: integer, minimum: 0, maximum: 64, default: 0}}
        - {name: format, in: query, schema: {type: string, enum: [f32, ndjson, glb], default: f32}}
      responses:
        '200':
          description: The frames (see the formats above).
          headers:
            X-Frame-Count: {schema: {type: integer}}
            X-Vertex-Count: {schema: {type: integer}}
          content:
            application/octet-stream: {schema: {type: string, format: binary}}
            application/x-ndjson: {schema: {type: string}}
            model/gltf-binary: {schema: {type: string, format: binary}}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
        '409': {$ref: '#/components/responses/Error'}
        '413': {$ref: '#/components/responses/Error'}
        '422': {$ref: '#/components/responses/Error'}
        '429': {$ref: '#/components/responses/Error'}
  /v1/sessions/{id}/blend:
    parameters: [{$ref: '#/components/parameters/id'}]
    post:
      summary: Blends of the poses with weights (one vector or a list), streamed.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [weights]
              additionalProperties: false
              properties:
                weights:
                  description: >-
                    One weight per pose of the session (else 400), or a list of such
                    vectors (at most --max-frames). Each vector is normalized to sum 1
                    (a zero sum is 400); a normalized weight must lie from −1 to 2.
                  oneOf:
                    - {type: array, items: {type: number}, minItems: 1}
                    - {type: array, items: {type: array, items: {type: number}, minItems: 1}, minItems: 1}
                method: {type: string, enum: [mms, linear, gradient]}
                refine: {type: integer, minimum: 0, maximum: 64, default: 0, description: Near-isometric refinement iterations after each frame's solve (0 none).}
                format: {type: string, enum: [f32, ndjson, glb]}
      responses:
        '200':
          description: The blended frames, in the order of the weight vectors.
          headers:
            X-Frame-Count: {schema: {type: integer}}
            X-Vertex-Count: {schema: {type: integer}}
          content:
            application/octet-stream: {schema: {type: string, format: binary}}
            application/x-ndjson: {schema: {type: string}}
            model/gltf-binary: {schema: {type: string, format: binary}}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
        '409': {$ref: '#/components/responses/Error'}
        '413': {$ref: '#/components/responses/Error'}
        '422': {$ref: '#/components/responses/Error'}
        '429': {$ref: '#/components/responses/Error'}
  /v1/sessions/{id}/animation:
    parameters: [{$ref: '#/components/parameters/id'}]
    post:
      summary: A keyframe animation as one glb (morph targets + a weights animation).
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [keys, frames]
              additionalProperties: false
              properties:
                keys: {type: array, items: {type: integer, minimum: 0, maximum: 255}, minItems: 2, maxItems: 1000, description: 'Poses of the session, in order (at most --max-keys).'}
                frames: {type: integer, minimum: 2, maximum: 2000, description: 'Also within --max-animation-mb (frames × vertices × 24 bytes).'}
                method: {type: string, enum: [mms, linear, gradient]}
                refine: {type: integer, minimum: 0, maximum: 64, default: 0, description: Near-isometric refinement iterations after each frame's solve (0 none).}
                fps: {type: number, exclusiveMinimum: 0, default: 24}
      responses:
        '200': {description: The animation., content: {model/gltf-binary: {schema: {type: string, format: binary}}}}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
        '409': {$ref: '#/components/responses/Error'}
        '413': {$ref: '#/components/responses/Error'}
        '422': {$ref: '#/components/responses/Error'}
        '429': {$ref: '#/components/responses/Error'}
  /v1/sessions/{id}/rig:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      summary: The pose configuration as a rig — a skinned glb animated over key poses.
      description: |
        One joint per near-rigid component, at its joint centre, parented by the part
        hierarchy, with inverse bind matrices; at most four influences per vertex
        (weight 1 inside a component; in the bands between components fitted,
        non-negative and summing to 1, to the poses and the service's own in-betweens,
        alternating with a refit of the joints' motions in each pose, as SSDR does).
        The animation "rig" has a LINEAR rotation key per joint and key pose (and a
        translation key where the joint's residual moves): a player's slerp between
        keys is the hierarchical pose interpolation (§5.1) of those refit motions. Key k is at time
        k · (frames − 1) / fps / (keys − 1). Corrective morph targets (applied before
        skinning) make the rig exact: one per key pose (named `pose p`), fully on at its
        keys, reproduces the pose; one per pair of different consecutive keys (`pose a
        to b at 0.5`), weighted 4s(1 − s) between them, makes the rig midway equal the
        service's mms in-between at δ = 0.5; a LINEAR "weights" channel drives them.
        From a glTF upload the rig is written into the asset (as every glb): the
        deformed mesh skinned at the reference pose.
      parameters:
        - {name: keys, in: query, required: true, schema: {type: string}, description: 'Poses of the session, comma separated, at least 2 (at most --max-keys).'}
        - {name: frames, in: query, required: true, schema: {type: integer, minimum: 2, maximum: 2000}, description: The animation's length in frames.}
        - {name: fps, in: query, schema: {type: number, exclusiveMinimum: 0, default: 24}}
      responses:
        '200': {description: The rig., content: {model/gltf-binary: {schema: {type: string, format: binary}}}}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
        '409': {$ref: '#/components/responses/Error'}
        '413': {$ref: '#/components/responses/Error'}
        '422': {$ref: '#/components/responses/Error'}
        '429': {$ref: '#/components/responses/Error'}
  /v1/jobs:
    get:
      summary: The jobs this server knows, oldest first.
      description: >-
        Those in the store when it started, those submitted or queried through it, and
        those its runner found in the store while idle. With one server: all.
      responses:
        '200':
          description: Jobs, oldest first.
          content:
            application/json:
              schema:
                type: object
                required: [jobs]
                additionalProperties: false
                properties:
                  jobs: {type: array, items: {$ref: '#/components/schemas/Job'}}
    post:
      summary: Submit a render-farm job over a session — an existing one, or one made from input URLs or an upload (runs from a persistent queue).
      description: |
        Requests run in order; each writes one output: `frames` and `blend` in their
        `format` (f32, ndjson or glb, as the streaming routes), `animation` and `rig` a
        glb. A job
        accepted survives restarts and completes once (a lease in the store; outputs
        already written are kept). The result is a tar: `manifest.json` and one file per
        request (`000-frames.f32`, `001-animation.glb`, …). Outputs are written to the
        store as they are solved; a job whose outputs would exceed --max-job-mb (sized
        from the session's vertex count) is refused with 413. A callback needs the server
        to have a --callback-secret (else 400). A request naming a pose the session does
        not have (a weight vector not one weight a pose, an animation key past its poses)
        is refused with 400; a session the job's upload or URLs made goes with it.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [requests]
              additionalProperties: false
              description: Exactly one of `session` or `inputs` (or send multipart, below).
              oneOf:
                - {required: [session]}
                - {required: [inputs]}
              properties:
                session: {type: string, pattern: '^[0-9a-f]{32}$'}
                inputs:
                  type: object
                  description: Input URLs (fetched under --allow-fetch) for a new session, with session options as in POST /v1/sessions.
                  required: [urls]
                  additionalProperties: false
                  properties:
                    urls: {type: array, items: {type: string}, minItems: 1}
                    options: {type: object, additionalProperties: {type: string}}
                callback:
                  type: string
                  description: |
                    POSTed a JSON notice when the job ends (job, session, status, error,
                    outputs, result, finished_ms), signed: header `X-Shapeshift-Signature:
                    sha256=<hex HMAC-SHA256 of the body with --callback-secret>`; retried
                    with backoff (6 tries from 0.5 s) until a 2xx. Same host rules as
                    input URLs (--allow-fetch).
                requests:
                  type: array
                  minItems: 1
                  items:
                    oneOf:
                      - type: object
                        required: [type, from, to]
                        additionalProperties: false
                        description: Exactly one of count or deltas.
                        properties:
                          type: {const: frames}
                          from: {type: integer, minimum: 0}
                          to: {type: integer, minimum: 0}
                          count: {type: integer, minimum: 1, maximum: 100000}
                          deltas: {type: array, items: {type: number, minimum: -1, maximum: 2}, minItems: 1, maxItems: 100000}
                          method: {type: string, enum: [mms, linear, gradient]}
                          refine: {type: integer, minimum: 0, maximum: 64, default: 0, description: Near-isometric refinement iterations after each frame's solve (0 none).}
                          format: {type: string, enum: [f32, ndjson, glb]}
                      - type: object
                        required: [type, weights]
                        additionalProperties: false
                        properties:
                          type: {const: blend}
                          weights: {type: array, items: {type: array, items: {type: number}, minItems: 1}, minItems: 1, maxItems: 100000, description: One vector per frame, one weight per pose (as POST …/blend).}
                          method: {type: string, enum: [mms, linear, gradient]}
                          refine: {type: integer, minimum: 0, maximum: 64, default: 0, description: Near-isometric refinement iterations after each frame's solve (0 none).}
                          format: {type: string, enum: [f32, ndjson, glb]}
                      - type: object
                        required: [type, keys, frames]
                        additionalProperties: false
                        properties:
                          type: {const: animation}
                          keys: {type: array, items: {type: integer, minimum: 0, maximum: 255}, minItems: 2, maxItems: 1000}
                          frames: {type: integer, minimum: 2, maximum: 2000}
                          method: {type: string, enum: [mms, linear, gradient]}
                          refine: {type: integer, minimum: 0, maximum: 64, default: 0, description: Near-isometric refinement iterations after each frame's solve (0 none).}
                          fps: {type: number, exclusiveMinimum: 0}
                      - type: object
                        required: [type, keys, frames]
                        additionalProperties: false
                        description: A rig glb (as GET …/rig); counts as one frame of progress.
                        properties:
                          type: {const: rig}
                          keys: {type: array, items: {type: integer, minimum: 0, maximum: 255}, minItems: 2, maxItems: 1000}
                          frames: {type: integer, minimum: 2, maximum: 2000}
                          fps: {type: number, exclusiveMinimum: 0}
          multipart/form-data:
            schema:
              type: object
              required: [job]
              description: |
                A job that brings its poses: the parts and fields of POST /v1/sessions
                (`pose`, `buffer`, `url`, session options) make a new session, and the
                `job` field is the job as JSON without `session` or `inputs`. Everything
                about the job (requests, callback host, queue room) is checked before the
                session is made, so a refused job leaves none.
              properties:
                job: {type: string, description: 'JSON: {"requests": [...], "callback": ...}'}
                pose: {type: array, items: {type: string, format: binary}}
                buffer: {type: array, items: {type: string, format: binary}}
                url: {type: array, items: {type: string}}
      responses:
        '202':
          description: Accepted.
          headers:
            Location: {schema: {type: string}}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
        '409': {$ref: '#/components/responses/Error'}
        '413': {$ref: '#/components/responses/Error'}
        '422': {$ref: '#/components/responses/Error'}
        '429': {$ref: '#/components/responses/Error'}
  /v1/jobs/{id}:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      summary: Status and progress of a job.
      responses:
        '200': {description: The job., content: {application/json: {schema: {$ref: '#/components/schemas/Job'}}}}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
    delete:
      summary: Cancel a job (if unfinished) and remove it and its outputs.
      responses:
        '204': {description: Cancelled and removed.}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
  /v1/jobs/{id}/result:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      summary: The job's outputs as one tar (manifest.json + one file per request).
      responses:
        '200': {description: The tar., content: {application/x-tar: {schema: {type: string, format: binary}}}}
        '400': {$ref: '#/components/responses/Error'}
        '404': {$ref: '#/components/responses/Error'}
        '409': {$ref: '#/components/responses/Error'}
