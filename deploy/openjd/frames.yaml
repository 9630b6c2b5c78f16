# A render-farm job for shapeshift frames (Open Job Description 2023-09, with task
# chunking: AWS Deadline Cloud's job format; `openjd run` runs it on one machine).
# Step Session uploads a folder of poses (or reuses a session id); step Frames fetches
# frames 0..LastFrame of the in-betweens From → To in chunks of ChunkSize, each chunk
# a task that writes one file per frame through the Python client (clients/python):
# OutputDir/frames/frame-000012.f32, numbered as in the whole sequence, so the files
# joined in order are the bytes of one request for all LastFrame + 1 frames.
# The workers need Python with `pip install shapeshift-client` (clients/python); a
# service token comes from the worker's SHAPESHIFT_TOKEN, never a job parameter.
specificationVersion: 'jobtemplate-2023-09'
extensions: [TASK_CHUNKING]
name: 'shapeshift frames {{Param.From}} to {{Param.To}}'
description: In-betweens of two poses by shapeshift, fetched in chunks of frames.
parameterDefinitions:
  - name: ServerUrl
    type: STRING
    description: The shapeshift service.
    default: http://127.0.0.1:8080
  - name: PosesDir
    type: PATH
    objectType: DIRECTORY
    dataFlow: IN
    description: Pose files (.obj, .glb, .gltf + .bin), uploaded in name order. Leave empty to use SessionId.
    default: ''
  - name: SessionId
    type: STRING
    description: An existing session (32 hexadecimal digits) to reuse instead of uploading PosesDir.
    default: ''
    maxLength: 32
  - name: From
    type: INT
    description: The pose the in-betweens start from (0-based).
    default: 0
    minValue: 0
  - name: To
    type: INT
    description: The pose they end at.
    default: 1
    minValue: 0
  - name: LastFrame
    type: INT
    description: Frames 0 to LastFrame, at δ = frame / LastFrame.
    default: 239
    minValue: 0
    maxValue: 99999
  - name: Refine
    type: INT
    description: Near-isometric refinement iterations of each frame (0 none).
    default: 0
    minValue: 0
    maxValue: 64
  - name: Method
    type: STRING
    allowedValues: [mms, linear, gradient]
    default: mms
  - name: Format
    type: STRING
    allowedValues: [f32, ndjson, glb]
    default: f32
  - name: ChunkSize
    type: INT
    description: Frames per task.
    default: 24
    minValue: 1
  - name: OutputDir
    type: PATH
    objectType: DIRECTORY
    dataFlow: OUT
    description: Where session-id and frames/ go.
  - name: Python
    type: STRING
    description: The Python interpreter with shapeshift-client installed.
    default: python3
steps:
  - name: Session
    script:
      actions:
        onRun:
          command: '{{Param.Python}}'
          args:
            - '-m'
            - shapeshift_client
            - '--url'
            - '{{Param.ServerUrl}}'
            - prepare
            - '--session-file'
            - '{{Param.OutputDir}}/session-id'
            - '--session'
            - '{{Param.SessionId}}'
            - '--poses-dir'
            - '{{Param.PosesDir}}'
  - name: Frames
    dependencies:
      - dependsOn: Session
    parameterSpace:
      taskParameterDefinitions:
        - name: Frame
          type: CHUNK[INT]
          range: '0-{{Param.LastFrame}}'
          chunks:
            defaultTaskCount: '{{Param.ChunkSize}}'
            rangeConstraint: CONTIGUOUS
    script:
      actions:
        onRun:
          command: '{{Param.Python}}'
          args:
            - '-m'
            - shapeshift_client
            - '--url'
            - '{{Param.ServerUrl}}'
            - frames
            - '--session-file'
            - '{{Param.OutputDir}}/session-id'
            - '--from'
            - '{{Param.From}}'
            - '--to'
            - '{{Param.To}}'
            - '--last-frame'
            - '{{Param.LastFrame}}'
            - '--frames'
            - '{{Task.Param.Frame}}'
            - '--refine'
            - '{{Param.Refine}}'
            - '--method'
            - '{{Param.Method}}'
            - '--format'
            - '{{Param.Format}}'
            - '--out-dir'
            - '{{Param.OutputDir}}/frames'
