openapi: 3.1.0
info:
  title: simguard
  description: 'Physics-anomaly guard and auto-rollback for RL training: runs, violations, restores, checkpoints,
    metrics.'
  version: '1'
paths:
  /healthz:
    get:
      tags:
      - ops
      summary: Healthz
      description: The process answers (used by the container's HEALTHCHECK).
      operationId: healthz_healthz_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /readyz:
    get:
      tags:
      - ops
      summary: Readyz
      description: The daemon is supervising its runs.
      operationId: readyz_readyz_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
        '503':
          description: not ready
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /metrics:
    get:
      tags:
      - ops
      summary: Prometheus
      description: 'Prometheus text format, per run and per detector. A run''s series carry only its id,
        so

        they stay one series across state changes; its state is `simguard_run_state` (1 for the

        state it is in, 0 for the others).'
      operationId: prometheus_metrics_get
      responses:
        '200':
          description: Successful Response
          content:
            text/plain:
              schema:
                type: string
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - HTTPBearer: []
  /api/v1/detectors:
    get:
      tags:
      - detectors
      summary: Detectors
      description: 'The guard''s detectors (in causal order) and the shipped per-model thresholds (read
        from

        the package''s files: a plain `def`, off the event loop).'
      operationId: detectors_api_v1_detectors_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/DetectorList'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - HTTPBearer: []
  /api/v1/info:
    get:
      tags:
      - ops
      summary: Info
      description: 'What the dashboard needs to know before it polls: is a token needed?'
      operationId: info_api_v1_info_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Info'
  /api/v1/runs:
    get:
      tags:
      - runs
      summary: List Runs
      operationId: list_runs_api_v1_runs_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RunList'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '304':
          description: not modified since the ETag given in If-None-Match
      security:
      - HTTPBearer: []
    post:
      tags:
      - runs
      summary: Create Run
      description: Builds the env, the networks and the first checkpoint (in the thread pool).
      operationId: create_run_api_v1_runs_post
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/CreateRun'
        required: true
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RunOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: the body is not sent as application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - HTTPBearer: []
  /api/v1/runs/{run_id}:
    get:
      tags:
      - runs
      summary: Get Run
      operationId: get_run_api_v1_runs__run_id__get
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: the run's id
          title: Run Id
        description: the run's id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RunOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '304':
          description: not modified since the ETag given in If-None-Match
    delete:
      tags:
      - runs
      summary: Delete Run
      description: Forget a run that is not active and remove its rows and files from the store.
      operationId: delete_run_api_v1_runs__run_id__delete
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: the run's id
          title: Run Id
        description: the run's id
      responses:
        '204':
          description: Successful Response
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/runs/{run_id}/pause:
    post:
      tags:
      - runs
      summary: Pause Run
      operationId: pause_run_api_v1_runs__run_id__pause_post
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: the run's id
          title: Run Id
        description: the run's id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RunOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/runs/{run_id}/resume:
    post:
      tags:
      - runs
      summary: Resume Run
      operationId: resume_run_api_v1_runs__run_id__resume_post
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: the run's id
          title: Run Id
        description: the run's id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RunOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/runs/{run_id}/stop:
    post:
      tags:
      - runs
      summary: Stop Run
      description: Checkpoints the run and ends its worker; answers once it has stopped.
      operationId: stop_run_api_v1_runs__run_id__stop_post
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: the run's id
          title: Run Id
        description: the run's id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RunOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/runs/{run_id}/restore:
    post:
      tags:
      - runs
      summary: Restore Run
      description: 'Bring the run''s learning state back to before `frame` (a live run restores in its

        worker; a stopped one is opened here).'
      operationId: restore_run_api_v1_runs__run_id__restore_post
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: the run's id
          title: Run Id
        description: the run's id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/RestoreRequest'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RestoreOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: the body is not sent as application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/runs/{run_id}/metrics:
    get:
      tags:
      - records
      summary: Metrics
      description: Time series (frame, episode return, loss, epsilon, fps), oldest first.
      operationId: metrics_api_v1_runs__run_id__metrics_get
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          title: Run Id
      - name: since
        in: query
        required: false
        schema:
          type: integer
          maximum: 9007199254740991
          minimum: -1
          description: only points with a frame above this
          default: -1
          title: Since
        description: only points with a frame above this
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 10000
          minimum: 1
          default: 2000
          title: Limit
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/MetricSeries'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '304':
          description: not modified since the ETag given in If-None-Match
  /api/v1/runs/{run_id}/violations:
    get:
      tags:
      - records
      summary: Violations
      description: Violation records with their evidence, by id (ascending).
      operationId: violations_api_v1_runs__run_id__violations_get
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          title: Run Id
      - name: since_id
        in: query
        required: false
        schema:
          type: integer
          maximum: 9007199254740991
          minimum: 0
          default: 0
          title: Since Id
      - name: detector
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            minLength: 1
            maxLength: 64
          - type: 'null'
          description: only this detector's
          enum:
          - instability
          - kinematics
          - penetration
          - tunnelling
          - energy
          - non_finite
          title: Detector
        description: only this detector's
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 10000
          minimum: 1
          default: 1000
          title: Limit
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ViolationList'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '304':
          description: not modified since the ETag given in If-None-Match
  /api/v1/runs/{run_id}/checkpoints:
    get:
      tags:
      - records
      summary: Checkpoints
      operationId: checkpoints_api_v1_runs__run_id__checkpoints_get
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          title: Run Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CheckpointList'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '304':
          description: not modified since the ETag given in If-None-Match
  /api/v1/runs/{run_id}/restores:
    get:
      tags:
      - records
      summary: Restores
      operationId: restores_api_v1_runs__run_id__restores_get
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          title: Run Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RestoreList'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '304':
          description: not modified since the ETag given in If-None-Match
  /api/v1/runs/{run_id}/audit:
    post:
      tags:
      - audit
      summary: Start Audit
      description: 'Re-simulate the run''s stored history and check it with the current detectors (and

        roll back or repair); answers at once with the job to poll. The run must have no worker

        (stop it first).'
      operationId: start_audit_api_v1_runs__run_id__audit_post
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: the run's id
          title: Run Id
        description: the run's id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/AuditRequest'
      responses:
        '202':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AuditJobOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: the body is not sent as application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/runs/{run_id}/audits/{job_id}:
    get:
      tags:
      - audit
      summary: Get Audit
      description: 'The job''s state, frames done of total, and once done the violations found, the

        divergence (if any) and the whole result.'
      operationId: get_audit_api_v1_runs__run_id__audits__job_id__get
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          description: the run's id
          title: Run Id
        description: the run's id
      - name: job_id
        in: path
        required: true
        schema:
          type: integer
          minimum: 1
          description: the audit job's id
          title: Job Id
        description: the audit job's id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AuditJobOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/runs/{run_id}/violations/{violation_id}/capsule:
    get:
      tags:
      - capsules
      summary: Capsule
      operationId: capsule_api_v1_runs__run_id__violations__violation_id__capsule_get
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          title: Run Id
      - name: violation_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740991
          minimum: 1
          title: Violation Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CapsuleOut'
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: rendering is not available on this server
  /api/v1/runs/{run_id}/violations/{violation_id}/capsule/states:
    get:
      tags:
      - capsules
      summary: States
      operationId: states_api_v1_runs__run_id__violations__violation_id__capsule_states_get
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          title: Run Id
      - name: violation_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740991
          minimum: 1
          title: Violation Id
      responses:
        '200':
          description: 'the capsule file, safetensors: `states` (steps + 1, state_size) and `actions`
            (steps, action_size), float64'
          content:
            application/octet-stream: {}
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: rendering is not available on this server
  /api/v1/runs/{run_id}/violations/{violation_id}/capsule/frames/{k}.png:
    get:
      tags:
      - capsules
      summary: Frame Png
      operationId: frame_png_api_v1_runs__run_id__violations__violation_id__capsule_frames__k__png_get
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          title: Run Id
      - name: violation_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740991
          minimum: 1
          title: Violation Id
      - name: k
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740991
          minimum: 0
          title: K
      responses:
        '200':
          description: state k of the capsule, rendered
          content:
            image/png: {}
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: rendering is not available on this server
  /api/v1/runs/{run_id}/violations/{violation_id}/capsule/clip.gif:
    get:
      tags:
      - capsules
      summary: Clip Gif
      operationId: clip_gif_api_v1_runs__run_id__violations__violation_id__capsule_clip_gif_get
      security:
      - HTTPBearer: []
      parameters:
      - name: run_id
        in: path
        required: true
        schema:
          type: string
          minLength: 1
          maxLength: 64
          title: Run Id
      - name: violation_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 9007199254740991
          minimum: 1
          title: Violation Id
      responses:
        '200':
          description: the capsule's states rendered as a looping animation
          content:
            image/gif: {}
        '401':
          description: missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: unknown run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: wrong state, or a frame that cannot be restored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: request body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid input
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: rendering is not available on this server
components:
  schemas:
    AuditDivergence:
      properties:
        frame:
          type: integer
          title: Frame
        field:
          type: string
          title: Field
        stored:
          title: Stored
        resimulated:
          title: Resimulated
      type: object
      required:
      - frame
      - field
      - stored
      - resimulated
      title: AuditDivergence
    AuditJobOut:
      properties:
        id:
          type: integer
          title: Id
        run_id:
          type: string
          title: Run Id
        state:
          type: string
          enum:
          - running
          - done
          - failed
          title: State
        action:
          type: string
          title: Action
        frames_done:
          type: integer
          title: Frames Done
        frames_total:
          type: integer
          title: Frames Total
        violations_found:
          anyOf:
          - type: integer
          - type: 'null'
          title: Violations Found
          description: new violations, once done
        divergence:
          anyOf:
          - $ref: '#/components/schemas/AuditDivergence'
          - type: 'null'
        started:
          type: number
          title: Started
        finished:
          anyOf:
          - type: number
          - type: 'null'
          title: Finished
        result:
          anyOf:
          - $ref: '#/components/schemas/AuditResult'
          - type: 'null'
        error:
          anyOf:
          - $ref: '#/components/schemas/ErrorBody'
          - type: 'null'
      type: object
      required:
      - id
      - run_id
      - state
      - action
      - frames_done
      - frames_total
      - violations_found
      - divergence
      - started
      - finished
      - result
      - error
      title: AuditJobOut
    AuditRequest:
      properties:
        from_frame:
          type: integer
          maximum: 9007199254740991.0
          minimum: 0.0
          title: From Frame
          description: audit from this frame
          default: 0
        profile:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Profile
          description: 'a detectors.Profile''s fields (default: the run''s)'
        detectors:
          anyOf:
          - items:
              type: string
            type: array
          - type: 'null'
          title: Detectors
          description: 'default: the run''s, else all'
        action:
          type: string
          enum:
          - none
          - rollback
          - repair
          title: Action
          description: 'rollback: exact restore before the first violation the run never saw; repair:
            its glitched replay rows become dead ends, weights kept'
          default: none
      additionalProperties: false
      type: object
      title: AuditRequest
      description: 'An audit''s options (service/audit/options.py: AuditOptions): `profile` inline only.'
      examples:
      - action: none
      - action: rollback
        detectors:
        - tunnelling
    AuditResult:
      properties:
        frames_stored:
          type: integer
          title: Frames Stored
        frames_resimulated:
          type: integer
          title: Frames Resimulated
        frames_skipped:
          additionalProperties:
            type: integer
          type: object
          title: Frames Skipped
        dead_ends:
          type: integer
          title: Dead Ends
        checkpoints_verified:
          type: integer
          title: Checkpoints Verified
        episodes:
          type: integer
          title: Episodes
        divergence:
          anyOf:
          - $ref: '#/components/schemas/AuditDivergence'
          - type: 'null'
        violations:
          items:
            $ref: '#/components/schemas/AuditViolation'
          type: array
          title: Violations
        new_violations:
          type: integer
          title: New Violations
        first_new_frame:
          anyOf:
          - type: integer
          - type: 'null'
          title: First New Frame
        by_detector:
          additionalProperties:
            items:
              type: integer
            type: array
          type: object
          title: By Detector
          description: new violations' frames by detector
        detectors:
          items:
            type: string
          type: array
          title: Detectors
        profile_source:
          type: string
          title: Profile Source
        seconds:
          type: number
          title: Seconds
        fps:
          type: number
          title: Fps
        cannot:
          anyOf:
          - type: string
          - type: 'null'
          title: Cannot
        action:
          type: string
          title: Action
        result:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Result
          description: the rollback's restore or the repair
      type: object
      required:
      - frames_stored
      - frames_resimulated
      - frames_skipped
      - dead_ends
      - checkpoints_verified
      - episodes
      - divergence
      - violations
      - new_violations
      - first_new_frame
      - by_detector
      - detectors
      - profile_source
      - seconds
      - fps
      - cannot
      - action
      - result
      title: AuditResult
    AuditViolation:
      properties:
        frame:
          type: integer
          title: Frame
        episode:
          type: integer
          title: Episode
        detector:
          type: string
          title: Detector
        severity:
          type: number
          title: Severity
        message:
          type: string
          title: Message
        seen:
          type: boolean
          title: Seen
          description: the run has a record of it
      type: object
      required:
      - frame
      - episode
      - detector
      - severity
      - message
      - seen
      title: AuditViolation
    CapsuleOut:
      properties:
        run_id:
          type: string
          title: Run Id
        violation_id:
          type: integer
          title: Violation Id
        env_id:
          anyOf:
          - type: string
          - type: 'null'
          title: Env Id
        frame:
          type: integer
          title: Frame
          description: the violating step
        first_frame:
          type: integer
          title: First Frame
          description: the window's first step
        steps:
          type: integer
          title: Steps
          description: 'steps in the window (states: one more)'
        at:
          type: integer
          title: At
          description: index of the violating step among the steps
        complete:
          type: boolean
          title: Complete
          description: 'false: the episode or run ended before the window'
        state_spec:
          type: integer
          title: State Spec
          description: mj_getState's spec of each state
        state_size:
          type: integer
          title: State Size
        action_size:
          type: integer
          title: Action Size
        bytes:
          type: integer
          title: Bytes
        sha256:
          type: string
          title: Sha256
        violations:
          items:
            additionalProperties: true
            type: object
          type: array
          title: Violations
          description: the violating step's violations
        states_url:
          type: string
          title: States Url
          description: 'the capsule file (safetensors: states, actions)'
        frame_url:
          type: string
          title: Frame Url
          description: a rendered state, {k} from 0 to steps
        clip_url:
          type: string
          title: Clip Url
          description: all states rendered as a looping GIF
      type: object
      required:
      - run_id
      - violation_id
      - env_id
      - frame
      - first_frame
      - steps
      - at
      - complete
      - state_spec
      - state_size
      - action_size
      - bytes
      - sha256
      - violations
      - states_url
      - frame_url
      - clip_url
      title: CapsuleOut
      description: 'A violation''s capsule: the physics of the steps around it (detectors/capsule.py).'
    CheckpointList:
      properties:
        run_id:
          type: string
          title: Run Id
        checkpoints:
          items:
            $ref: '#/components/schemas/CheckpointOut'
          type: array
          title: Checkpoints
      type: object
      required:
      - run_id
      - checkpoints
      title: CheckpointList
    CheckpointOut:
      properties:
        frame:
          type: integer
          title: Frame
        digest:
          type: string
          title: Digest
        bytes:
          type: integer
          title: Bytes
        reason:
          type: string
          title: Reason
        created:
          type: number
          title: Created
        replay_size:
          type: integer
          title: Replay Size
      type: object
      required:
      - frame
      - digest
      - bytes
      - reason
      - created
      - replay_size
      title: CheckpointOut
    CheckpointSummary:
      properties:
        count:
          type: integer
          title: Count
        oldest_frame:
          anyOf:
          - type: integer
          - type: 'null'
          title: Oldest Frame
        newest_frame:
          anyOf:
          - type: integer
          - type: 'null'
          title: Newest Frame
      type: object
      required:
      - count
      - oldest_frame
      - newest_frame
      title: CheckpointSummary
    CreateRun:
      properties:
        env_id:
          type: string
          minLength: 1
          title: Env Id
        env_kwargs:
          additionalProperties:
            anyOf:
            - type: string
            - type: integer
            - type: number
            - type: boolean
          type: object
          title: Env Kwargs
        seed:
          type: integer
          exclusiveMaximum: 9.223372036854776e+18
          minimum: 0.0
          title: Seed
          default: 0
        algo:
          type: string
          enum:
          - dqn
          - double_dqn
          - dueling_dqn
          - sac
          - td3
          title: Algo
          default: double_dqn
        loss:
          type: string
          enum:
          - huber
          - mse
          title: Loss
          default: huber
        gamma:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Gamma
          default: 0.99
        lr:
          type: number
          exclusiveMaximum: 1.0
          exclusiveMinimum: 0.0
          title: Lr
          default: 0.001
        batch_size:
          type: integer
          minimum: 1.0
          title: Batch Size
          default: 64
        hidden_sizes:
          items:
            type: integer
          type: array
          title: Hidden Sizes
          default:
          - 128
          - 128
        replay_capacity:
          type: integer
          minimum: 2.0
          title: Replay Capacity
          default: 50000
        block_size:
          type: integer
          minimum: 1.0
          title: Block Size
          default: 1000
        learning_starts:
          type: integer
          minimum: 0.0
          title: Learning Starts
          default: 1000
        train_every:
          type: integer
          minimum: 1.0
          title: Train Every
          default: 1
        gradient_steps:
          type: integer
          minimum: 1.0
          title: Gradient Steps
          default: 1
        target_update_every:
          type: integer
          minimum: 1.0
          title: Target Update Every
          default: 500
        epsilon_start:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Epsilon Start
          default: 1.0
        epsilon_end:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Epsilon End
          default: 0.05
        epsilon_decay_frames:
          type: integer
          minimum: 1.0
          title: Epsilon Decay Frames
          default: 10000
        max_grad_norm:
          anyOf:
          - type: number
            exclusiveMinimum: 0.0
          - type: 'null'
          title: Max Grad Norm
          default: 10.0
        reward_scale:
          type: number
          exclusiveMaximum: 1000000.0
          exclusiveMinimum: 0.0
          title: Reward Scale
          default: 1.0
        action_bins:
          type: integer
          maximum: 255.0
          minimum: 2.0
          title: Action Bins
          default: 5
        noisy:
          type: boolean
          title: Noisy
          default: false
        noisy_sigma0:
          type: number
          exclusiveMinimum: 0.0
          title: Noisy Sigma0
          default: 0.5
        prioritized:
          type: boolean
          title: Prioritized
          default: false
        per_alpha:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Per Alpha
          default: 0.6
        per_beta:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Per Beta
          default: 0.4
        per_beta_frames:
          type: integer
          minimum: 1.0
          title: Per Beta Frames
          default: 100000
        per_eps:
          type: number
          exclusiveMinimum: 0.0
          title: Per Eps
          default: 1.0e-06
        tau:
          type: number
          maximum: 1.0
          exclusiveMinimum: 0.0
          title: Tau
          default: 0.005
        ent_coef:
          anyOf:
          - type: number
            exclusiveMinimum: 0.0
          - type: 'null'
          title: Ent Coef
        action_noise:
          type: number
          minimum: 0.0
          title: Action Noise
          default: 0.1
        target_noise:
          type: number
          minimum: 0.0
          title: Target Noise
          default: 0.2
        noise_clip:
          type: number
          minimum: 0.0
          title: Noise Clip
          default: 0.5
        policy_delay:
          type: integer
          minimum: 1.0
          title: Policy Delay
          default: 2
        guard:
          anyOf:
          - type: boolean
          - type: 'null'
          title: Guard
        guard_profile:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Guard Profile
          description: 'the guard''s thresholds: detectors.Profile''s fields inline (a path is refused:
            the server reads no files)'
        guard_detectors:
          anyOf:
          - items:
              type: string
            type: array
          - type: 'null'
          title: Guard Detectors
          description: 'a subset of the detectors (default: all)'
        calibrate_steps:
          type: integer
          maximum: 100000.0
          minimum: 0.0
          title: Calibrate Steps
          default: 0
        on_violation:
          type: string
          enum:
          - rollback
          - quarantine
          - alert
          title: On Violation
          default: rollback
        restore_mode:
          type: string
          enum:
          - exact
          - paper
          title: Restore Mode
          default: exact
        restore_new_episode:
          type: boolean
          title: Restore New Episode
          default: true
        glitch_terminal:
          type: boolean
          title: Glitch Terminal
          default: true
        detection:
          type: string
          enum:
          - inline
          - deferred
          title: Detection
          default: inline
        detection_lag:
          type: integer
          maximum: 100000.0
          minimum: 1.0
          title: Detection Lag
          default: 500
        late_rollback:
          type: string
          enum:
          - exact
          - weights
          title: Late Rollback
          default: exact
        train_on:
          type: string
          enum:
          - all
          - checked
          title: Train On
          default: all
        retention_bytes:
          type: integer
          minimum: 65536.0
          title: Retention Bytes
          default: 1073741824
        capsule_max:
          type: integer
          maximum: 1000000.0
          minimum: 0.0
          title: Capsule Max
          default: 100
        total_frames:
          anyOf:
          - type: integer
            maximum: 9007199254740991.0
            minimum: 1.0
          - type: 'null'
          title: Total Frames
      additionalProperties: false
      type: object
      required:
      - env_id
      title: CreateRun
      description: 'A RunConfig, plus how many frames to train (none: until stopped).'
      examples:
      - block_size: 500
        env_id: CartPole-v1
        hidden_sizes:
        - 32
        learning_starts: 500
        replay_capacity: 2000
        seed: 1
        total_frames: 3000
    DetectorList:
      properties:
        detectors:
          items:
            $ref: '#/components/schemas/DetectorOut'
          type: array
          title: Detectors
        profiles:
          additionalProperties:
            additionalProperties: true
            type: object
          type: object
          title: Profiles
          description: shipped thresholds per model
      type: object
      required:
      - detectors
      - profiles
      title: DetectorList
    DetectorOut:
      properties:
        name:
          type: string
          title: Name
        order:
          type: integer
          title: Order
      type: object
      required:
      - name
      - order
      title: DetectorOut
    ErrorBody:
      properties:
        status:
          type: integer
          title: Status
        error:
          type: string
          title: Error
          description: the error's class, e.g. InvalidValue, RunNotFound
        message:
          type: string
          title: Message
        field:
          anyOf:
          - type: string
          - type: 'null'
          title: Field
        value:
          title: Value
        errors:
          items:
            additionalProperties: true
            type: object
          type: array
          title: Errors
      type: object
      required:
      - status
      - error
      - message
      title: ErrorBody
    GuardOut:
      properties:
        detectors:
          items:
            type: string
          type: array
          title: Detectors
          description: the detectors the guard runs, in causal order
        source:
          type: string
          title: Source
          description: 'where its profile came from: inline, file, calibrated (calibrate_steps), shipped
            (for the env id) or default (derived from the model)'
        profile:
          additionalProperties: true
          type: object
          title: Profile
          description: 'the thresholds in use (detectors.Profile''s fields; null energy tolerances: derived
            from the model)'
      type: object
      required:
      - detectors
      - source
      - profile
      title: GuardOut
    Health:
      properties:
        status:
          type: string
          title: Status
      type: object
      required:
      - status
      title: Health
    Info:
      properties:
        version:
          type: string
          title: Version
        auth:
          type: boolean
          title: Auth
        auth_reads:
          type: boolean
          title: Auth Reads
        max_concurrent_runs:
          type: integer
          title: Max Concurrent Runs
        data_dir:
          type: string
          title: Data Dir
      type: object
      required:
      - version
      - auth
      - auth_reads
      - max_concurrent_runs
      - data_dir
      title: Info
    MetricPoint:
      properties:
        frame:
          type: integer
          title: Frame
        episode:
          type: integer
          title: Episode
        episode_return:
          anyOf:
          - type: number
          - type: 'null'
          title: Episode Return
          description: mean return of episodes ended since the previous point
        loss:
          anyOf:
          - type: number
          - type: 'null'
          title: Loss
        epsilon:
          type: number
          title: Epsilon
        fps:
          type: number
          title: Fps
        t:
          type: number
          title: T
          description: when the worker took the sample (Unix time, s)
      type: object
      required:
      - frame
      - episode
      - episode_return
      - loss
      - epsilon
      - fps
      - t
      title: MetricPoint
    MetricSeries:
      properties:
        run_id:
          type: string
          title: Run Id
        points:
          items:
            $ref: '#/components/schemas/MetricPoint'
          type: array
          title: Points
        next_since:
          type: integer
          title: Next Since
          description: pass as `since` to get only newer points
      type: object
      required:
      - run_id
      - points
      - next_since
      title: MetricSeries
    ReplayWindow:
      properties:
        oldest_frame:
          type: integer
          title: Oldest Frame
        newest_frame:
          type: integer
          title: Newest Frame
        size:
          type: integer
          title: Size
        capacity:
          type: integer
          title: Capacity
      type: object
      required:
      - oldest_frame
      - newest_frame
      - size
      - capacity
      title: ReplayWindow
    RestoreList:
      properties:
        run_id:
          type: string
          title: Run Id
        restores:
          items:
            $ref: '#/components/schemas/RestoreOut'
          type: array
          title: Restores
      type: object
      required:
      - run_id
      - restores
      title: RestoreList
    RestoreOut:
      properties:
        id:
          type: integer
          title: Id
        mode:
          type: string
          title: Mode
        reason:
          type: string
          title: Reason
        violation_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Violation Id
        target_frame:
          type: integer
          title: Target Frame
        checkpoint_frame:
          anyOf:
          - type: integer
          - type: 'null'
          title: Checkpoint Frame
        case:
          anyOf:
          - type: integer
          - type: 'null'
          title: Case
        frame_before:
          type: integer
          title: Frame Before
        frame_after:
          type: integer
          title: Frame After
        frames_discarded:
          type: integer
          title: Frames Discarded
        quarantined:
          type: integer
          title: Quarantined
        weights_source:
          type: string
          title: Weights Source
        seconds:
          type: number
          title: Seconds
        reseed:
          type: integer
          title: Reseed
      type: object
      required:
      - id
      - mode
      - reason
      - violation_id
      - target_frame
      - checkpoint_frame
      - case
      - frame_before
      - frame_after
      - frames_discarded
      - quarantined
      - weights_source
      - seconds
      - reseed
      title: RestoreOut
    RestoreRequest:
      properties:
        frame:
          type: integer
          maximum: 9007199254740991.0
          minimum: 0.0
          title: Frame
          description: the first frame to throw away
        mode:
          anyOf:
          - type: string
            enum:
            - exact
            - paper
          - type: 'null'
          title: Mode
          description: 'default: the run''s restore_mode'
      additionalProperties: false
      type: object
      required:
      - frame
      title: RestoreRequest
      examples:
      - frame: 0
    RunConfig:
      properties:
        env_id:
          type: string
          minLength: 1
          title: Env Id
        env_kwargs:
          additionalProperties:
            anyOf:
            - type: string
            - type: integer
            - type: number
            - type: boolean
          type: object
          title: Env Kwargs
        seed:
          type: integer
          exclusiveMaximum: 9.223372036854776e+18
          minimum: 0.0
          title: Seed
          default: 0
        algo:
          type: string
          enum:
          - dqn
          - double_dqn
          - dueling_dqn
          - sac
          - td3
          title: Algo
          default: double_dqn
        loss:
          type: string
          enum:
          - huber
          - mse
          title: Loss
          default: huber
        gamma:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Gamma
          default: 0.99
        lr:
          type: number
          exclusiveMaximum: 1.0
          exclusiveMinimum: 0.0
          title: Lr
          default: 0.001
        batch_size:
          type: integer
          minimum: 1.0
          title: Batch Size
          default: 64
        hidden_sizes:
          items:
            type: integer
          type: array
          title: Hidden Sizes
          default:
          - 128
          - 128
        replay_capacity:
          type: integer
          minimum: 2.0
          title: Replay Capacity
          default: 50000
        block_size:
          type: integer
          minimum: 1.0
          title: Block Size
          default: 1000
        learning_starts:
          type: integer
          minimum: 0.0
          title: Learning Starts
          default: 1000
        train_every:
          type: integer
          minimum: 1.0
          title: Train Every
          default: 1
        gradient_steps:
          type: integer
          minimum: 1.0
          title: Gradient Steps
          default: 1
        target_update_every:
          type: integer
          minimum: 1.0
          title: Target Update Every
          default: 500
        epsilon_start:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Epsilon Start
          default: 1.0
        epsilon_end:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Epsilon End
          default: 0.05
        epsilon_decay_frames:
          type: integer
          minimum: 1.0
          title: Epsilon Decay Frames
          default: 10000
        max_grad_norm:
          anyOf:
          - type: number
            exclusiveMinimum: 0.0
          - type: 'null'
          title: Max Grad Norm
          default: 10.0
        reward_scale:
          type: number
          exclusiveMaximum: 1000000.0
          exclusiveMinimum: 0.0
          title: Reward Scale
          default: 1.0
        action_bins:
          type: integer
          maximum: 255.0
          minimum: 2.0
          title: Action Bins
          default: 5
        noisy:
          type: boolean
          title: Noisy
          default: false
        noisy_sigma0:
          type: number
          exclusiveMinimum: 0.0
          title: Noisy Sigma0
          default: 0.5
        prioritized:
          type: boolean
          title: Prioritized
          default: false
        per_alpha:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Per Alpha
          default: 0.6
        per_beta:
          type: number
          maximum: 1.0
          minimum: 0.0
          title: Per Beta
          default: 0.4
        per_beta_frames:
          type: integer
          minimum: 1.0
          title: Per Beta Frames
          default: 100000
        per_eps:
          type: number
          exclusiveMinimum: 0.0
          title: Per Eps
          default: 1.0e-06
        tau:
          type: number
          maximum: 1.0
          exclusiveMinimum: 0.0
          title: Tau
          default: 0.005
        ent_coef:
          anyOf:
          - type: number
            exclusiveMinimum: 0.0
          - type: 'null'
          title: Ent Coef
        action_noise:
          type: number
          minimum: 0.0
          title: Action Noise
          default: 0.1
        target_noise:
          type: number
          minimum: 0.0
          title: Target Noise
          default: 0.2
        noise_clip:
          type: number
          minimum: 0.0
          title: Noise Clip
          default: 0.5
        policy_delay:
          type: integer
          minimum: 1.0
          title: Policy Delay
          default: 2
        guard:
          anyOf:
          - type: boolean
          - type: 'null'
          title: Guard
        guard_profile:
          anyOf:
          - additionalProperties: true
            type: object
          - type: string
          - type: 'null'
          title: Guard Profile
        guard_detectors:
          anyOf:
          - items:
              type: string
            type: array
          - type: 'null'
          title: Guard Detectors
        calibrate_steps:
          type: integer
          maximum: 100000.0
          minimum: 0.0
          title: Calibrate Steps
          default: 0
        on_violation:
          type: string
          enum:
          - rollback
          - quarantine
          - alert
          title: On Violation
          default: rollback
        restore_mode:
          type: string
          enum:
          - exact
          - paper
          title: Restore Mode
          default: exact
        restore_new_episode:
          type: boolean
          title: Restore New Episode
          default: true
        glitch_terminal:
          type: boolean
          title: Glitch Terminal
          default: true
        detection:
          type: string
          enum:
          - inline
          - deferred
          title: Detection
          default: inline
        detection_lag:
          type: integer
          maximum: 100000.0
          minimum: 1.0
          title: Detection Lag
          default: 500
        late_rollback:
          type: string
          enum:
          - exact
          - weights
          title: Late Rollback
          default: exact
        train_on:
          type: string
          enum:
          - all
          - checked
          title: Train On
          default: all
        retention_bytes:
          type: integer
          minimum: 65536.0
          title: Retention Bytes
          default: 1073741824
        capsule_max:
          type: integer
          maximum: 1000000.0
          minimum: 0.0
          title: Capsule Max
          default: 100
      additionalProperties: false
      type: object
      required:
      - env_id
      title: RunConfig
      description: 'Hyperparameters and policies of one run. Frozen: a run''s config never changes.


        `env_kwargs` go to gymnasium.make (e.g. a MuJoCo env''s `xml_file`). `guard=None` means:

        on for MuJoCo envs, off otherwise. `replay_capacity` must be a multiple

        of `block_size` (blocks then map onto whole ring-buffer slot ranges) and hold at least two

        blocks (the paper''s case 3 refills two blocks).


        The guard''s choice: `guard_profile` is a `detectors.Profile` as a dict of its fields (or a

        Profile), or a path to a profile JSON file; `guard_detectors` a subset of

        `detectors.DETECTOR_ORDER` (None: all); `calibrate_steps` > 0 calibrates the guard on the

        run''s env before training. `Run.create` resolves them once (reads the file, calibrates)

        and stores the config with the profile in use inline, so a reopened run uses exactly the

        same thresholds.'
    RunList:
      properties:
        runs:
          items:
            $ref: '#/components/schemas/RunOut'
          type: array
          title: Runs
      type: object
      required:
      - runs
      title: RunList
    RunOut:
      properties:
        id:
          type: string
          title: Id
        env_id:
          type: string
          title: Env Id
        state:
          type: string
          enum:
          - pending
          - running
          - paused
          - stopped
          - failed
          - finished
          title: State
        error:
          anyOf:
          - type: string
          - type: 'null'
          title: Error
        created:
          type: number
          title: Created
        total_frames:
          anyOf:
          - type: integer
          - type: 'null'
          title: Total Frames
        frame:
          type: integer
          title: Frame
        episodes:
          anyOf:
          - type: integer
          - type: 'null'
          title: Episodes
        updates:
          anyOf:
          - type: integer
          - type: 'null'
          title: Updates
        last_return:
          anyOf:
          - type: number
          - type: 'null'
          title: Last Return
        mean_return:
          anyOf:
          - type: number
          - type: 'null'
          title: Mean Return
        loss:
          anyOf:
          - type: number
          - type: 'null'
          title: Loss
        epsilon:
          anyOf:
          - type: number
          - type: 'null'
          title: Epsilon
        fps:
          anyOf:
          - type: number
          - type: 'null'
          title: Fps
        violations:
          additionalProperties:
            type: integer
          type: object
          title: Violations
          description: violation count by detector
        restores:
          type: integer
          title: Restores
        replay_window:
          anyOf:
          - $ref: '#/components/schemas/ReplayWindow'
          - type: 'null'
        oldest_restorable_frame:
          anyOf:
          - type: integer
          - type: 'null'
          title: Oldest Restorable Frame
        checkpoints:
          $ref: '#/components/schemas/CheckpointSummary'
        storage_bytes:
          type: integer
          title: Storage Bytes
        digest:
          anyOf:
          - type: string
          - type: 'null'
          title: Digest
          description: digest of the newest checkpoint
        digest_frame:
          anyOf:
          - type: integer
          - type: 'null'
          title: Digest Frame
        resumed_from:
          anyOf:
          - type: integer
          - type: 'null'
          title: Resumed From
          description: the frame this worker resumed at
        update_impl:
          anyOf:
          - type: string
            enum:
            - native
            - python
            - pending
          - type: 'null'
          title: Update Impl
          description: 'which implementation runs the learner''s update (without a live worker: ran, in
            its last report): native (SAC''s and TD3''s in C++), python (the reference: the DQN family,
            and SAC or TD3 where the native one cannot build), pending (before the first update); null
            where no worker has reported it'
        update_impl_reason:
          anyOf:
          - type: string
          - type: 'null'
          title: Update Impl Reason
          description: why the Python update runs where the native one was wanted (the build's error,
            say); null otherwise
        torch_threads:
          anyOf:
          - type: integer
          - type: 'null'
          title: Torch Threads
          description: 'its worker''s torch threads (the daemon''s automatic count: two for SAC''s and
            TD3''s native update while the runs training leave each two cores, one otherwise; without
            a live worker: in its last report); null where no worker has reported it'
        guard:
          anyOf:
          - $ref: '#/components/schemas/GuardOut'
          - type: 'null'
          description: 'the physics guard in use; null: off'
        config:
          $ref: '#/components/schemas/RunConfig'
      type: object
      required:
      - id
      - env_id
      - state
      - error
      - created
      - total_frames
      - frame
      - episodes
      - updates
      - last_return
      - mean_return
      - loss
      - epsilon
      - fps
      - violations
      - restores
      - replay_window
      - oldest_restorable_frame
      - checkpoints
      - storage_bytes
      - digest
      - digest_frame
      - resumed_from
      - update_impl
      - update_impl_reason
      - torch_threads
      - guard
      - config
      title: RunOut
    ViolationList:
      properties:
        run_id:
          type: string
          title: Run Id
        violations:
          items:
            $ref: '#/components/schemas/ViolationOut'
          type: array
          title: Violations
        next_since_id:
          type: integer
          title: Next Since Id
      type: object
      required:
      - run_id
      - violations
      - next_since_id
      title: ViolationList
    ViolationOut:
      properties:
        id:
          type: integer
          title: Id
        frame:
          type: integer
          title: Frame
        episode:
          type: integer
          title: Episode
        detector:
          type: string
          title: Detector
        severity:
          anyOf:
          - type: number
          - type: 'null'
          title: Severity
          description: 'measured / threshold; null: infinite (NaN)'
        message:
          type: string
          title: Message
        evidence:
          additionalProperties: true
          type: object
          title: Evidence
        action:
          type: string
          title: Action
        restore_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Restore Id
        created:
          type: number
          title: Created
      type: object
      required:
      - id
      - frame
      - episode
      - detector
      - severity
      - message
      - evidence
      - action
      - restore_id
      - created
      title: ViolationOut
  securitySchemes:
    HTTPBearer:
      type: http
      description: SIMGUARD_API_TOKEN, when the daemon has one
      scheme: bearer
