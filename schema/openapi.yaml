openapi: 3.0.3
info:
  title: granpack ensemble service
  version: "1"
  description: |
    Sweeps of DEM packing runs: submit a grid of size distributions × LJ well depths ε ×
    realizations, follow its progress, read per-cell ensemble figures and φ(ε) fits.
    SI units everywhere; key names carry the unit where one applies (epsilon_J, time_s).
    Times are Unix seconds. Every error is an Error object. The server binds 127.0.0.1 unless
    started with --host. Any route may answer 503 (error "store unavailable", the database's
    own message in detail) when the database stays locked past its 10 s wait or fails; nothing
    was changed, and the request may be sent again. A route asked with a method it does not
    take answers 405 (error "method not allowed", with an Allow header); an unknown path 404.
servers:
  - url: http://127.0.0.1:8750
paths:
  /v1/health:
    get:
      summary: Liveness, versions and queue counts
      responses:
        "200":
          description: Server is up
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Health"}
  /v1/sweeps:
    post:
      summary: Submit a sweep (schema/sweep.schema.json)
      description: |
        Validated completely before anything is stored. Runs whose canonical parameters
        (scene, seed, engine version) match a done run are stored as done, reusing that result.
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "sweep.schema.json"}
      responses:
        "201":
          description: Stored; its runs are queued
          headers:
            Location: {schema: {type: string}, description: "/v1/sweeps/{id}"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/SweepCreated"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "503": {$ref: "#/components/responses/Unavailable"}
    get:
      summary: All sweeps, oldest first
      responses:
        "200":
          description: Sweep summaries
          content:
            application/json:
              schema:
                type: object
                properties:
                  sweeps: {type: array, items: {$ref: "#/components/schemas/SweepSummary"}}
  /v1/sweeps/{id}:
    get:
      summary: Counts per state, progress, ETA, running and failed runs
      parameters: [{$ref: "#/components/parameters/Id"}]
      responses:
        "200":
          description: Status
          content:
            application/json:
              schema: {$ref: "#/components/schemas/SweepStatus"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/sweeps/{id}/runs:
    get:
      summary: Every run of a sweep with its state
      parameters: [{$ref: "#/components/parameters/Id"}]
      responses:
        "200":
          description: Runs
          content:
            application/json:
              schema:
                type: object
                properties:
                  sweep_id: {type: integer}
                  runs: {type: array, items: {$ref: "#/components/schemas/RunBrief"}}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/sweeps/{id}/results:
    get:
      summary: Per distribution × ε mean ± standard error of final φ and z; φ(ε) fit per distribution
      description: |
        Computed from the done runs. final: the sweep has ended, no run is queued or running (its
        fits are stored, and final too). One case still changes a final sweep: a run that failed
        because its worker's lease ran out, whose worker was alive after all and hands in its
        result; the run is then done, the sweep's figures and fits are computed again, and
        finished_at moves. complete: it has ended with every run done (a cancelled sweep, or one
        with failed runs, is final and not complete). The fit
        φ(ε) = φmax − A·exp(B·ε) is least squares over every done realization (unweighted, so
        parameter errors come from the realizations' scatter); it needs 4 distinct ε.
        A finished sweep's fits are stored and returned from then on.
      parameters: [{$ref: "#/components/parameters/Id"}]
      responses:
        "200":
          description: Results
          content:
            application/json:
              schema: {$ref: "#/components/schemas/SweepResults"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/sweeps/{id}/cancel:
    post:
      summary: Cancel a sweep
      description: Queued runs become cancelled; running runs are told to stop at their next heartbeat. A finished sweep keeps its state (cancelled_runs 0).
      parameters: [{$ref: "#/components/parameters/Id"}]
      responses:
        "200":
          description: Cancelled
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: integer}
                  cancelled_runs: {type: integer}
                  state: {type: string}
                  counts: {$ref: "#/components/schemas/Counts"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/runs/{id}:
    get:
      summary: One run's figures and provenance (seed, engine version, host, timings)
      parameters: [{$ref: "#/components/parameters/Id"}]
      responses:
        "200":
          description: Run
          content:
            application/json:
              schema: {$ref: "#/components/schemas/RunDetail"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/runs/{id}/series:
    get:
      summary: φ, z and kinetic energy against time
      parameters:
        - {$ref: "#/components/parameters/Id"}
        - name: max_points
          in: query
          required: false
          description: At most this many evenly spaced samples, the first and last among them.
          schema: {type: integer, minimum: 1}
      responses:
        "200":
          description: Columns of equal length
          content:
            application/json:
              schema:
                type: object
                properties:
                  run_id: {type: integer}
                  result_of_run: {type: integer, description: the run whose result this is (differs when reused)}
                  points: {type: integer}
                  total_points: {type: integer}
                  time_s: {type: array, items: {type: number}}
                  phi: {type: array, items: {type: number}}
                  z: {type: array, items: {type: number}}
                  ke_translational_J: {type: array, items: {type: number}, description: per particle}
                  ke_rotational_J: {type: array, items: {type: number}, description: per particle}
        "400": {$ref: "#/components/responses/BadRequest"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
  /v1/runs/{id}/rdf:
    get:
      summary: Radial distribution function of the final packing
      parameters: [{$ref: "#/components/parameters/Id"}]
      responses:
        "200":
          description: Columns of equal length
          content:
            application/json:
              schema:
                type: object
                properties:
                  run_id: {type: integer}
                  result_of_run: {type: integer}
                  r_m: {type: array, items: {type: number}, description: shell centres}
                  g_paper: {type: array, items: {type: number}, description: "eqs. 14-15, sums to 1"}
                  g_ideal: {type: array, items: {type: number}, description: ideal-gas normalised}
        "404":
          description: No such run, or the run's scene set outputs.rdf to false (the detail says which)
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
        "409": {$ref: "#/components/responses/Conflict"}
  /v1/workers/claim:
    post:
      summary: (workers) Lease the oldest queued run
      description: Expired leases go back to the queue first. Worker names starting with "local-" are the server's own.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [worker]
              properties:
                worker: {type: string}
                host: {type: string}
      responses:
        "200":
          description: A run to execute
          content:
            application/json:
              schema:
                type: object
                properties:
                  run_id: {type: integer}
                  sweep_id: {type: integer}
                  seed: {type: integer}
                  attempt: {type: integer}
                  scene: {type: object, description: canonical scene}
                  lease_seconds: {type: number}
                  lease_expires_at: {type: number}
        "204": {description: Nothing queued}
        "400": {$ref: "#/components/responses/BadRequest"}
  /v1/runs/{id}/heartbeat:
    post:
      summary: (workers) Renew a lease and report progress
      parameters: [{$ref: "#/components/parameters/Id"}]
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [worker]
              properties:
                worker: {type: string}
                progress: {type: number, minimum: 0, maximum: 1, description: "clamped to [0, 1]; left out (or not a number), the progress reported before stays"}
                eta_seconds: {type: number, minimum: 0, nullable: true, description: "a negative or non-finite one is dropped"}
      responses:
        "200":
          description: continue = false means stop (cancelled, lease lost or run finished)
          content:
            application/json:
              schema:
                type: object
                properties:
                  continue: {type: boolean}
                  lease_seconds: {type: number}
                  reason: {type: string}
        "400": {$ref: "#/components/responses/BadRequest"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/runs/{id}/result:
    post:
      summary: (workers) Hand in a result; idempotent
      description: |
        Stored in one transaction with its series and RDF. A repeated post answers
        already_done; a result for a cancelled run is discarded. A result holding figures
        no run reports (not finite; φ outside [0, 1]; z, an energy, a time, a count or an
        RDF value below zero; dt not above zero; series times that go back) is a 400
        naming the field, and stores nothing.
      parameters: [{$ref: "#/components/parameters/Id"}]
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [worker, result]
              properties:
                worker: {type: string}
                result: {$ref: "#/components/schemas/WireResult"}
      responses:
        "200":
          description: Outcome
          content:
            application/json:
              schema:
                type: object
                properties:
                  outcome: {type: string, enum: [stored, already_done, discarded]}
                  stored: {type: boolean}
        "400": {$ref: "#/components/responses/BadRequest"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/runs/{id}/fail:
    post:
      summary: (workers) Report a failed attempt
      description: retryable failures go back to the queue while attempts remain; others fail the run.
      parameters: [{$ref: "#/components/parameters/Id"}]
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [worker, error]
              properties:
                worker: {type: string}
                error: {type: string}
                retryable: {type: boolean, default: false}
      responses:
        "200":
          description: Outcome
          content:
            application/json:
              schema:
                type: object
                properties:
                  outcome: {type: string, enum: [requeued, failed, ignored]}
        "400": {$ref: "#/components/responses/BadRequest"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/runs/{id}/release:
    post:
      summary: (workers) Give a lease back without charging the attempt (worker shutting down)
      parameters: [{$ref: "#/components/parameters/Id"}]
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [worker]
              properties:
                worker: {type: string}
      responses:
        "200":
          description: Outcome
          content:
            application/json:
              schema:
                type: object
                properties:
                  released: {type: boolean}
        "400": {$ref: "#/components/responses/BadRequest"}
components:
  parameters:
    Id:
      name: id
      in: path
      required: true
      schema: {type: integer, minimum: 1}
  responses:
    BadRequest:
      description: Bad input; nothing was stored
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    NotFound:
      description: No such id or route
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    Conflict:
      description: Not in a state that allows it (e.g. the series of a run not done yet)
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    Unavailable:
      description: The database stayed locked or failed; nothing was changed, and the request may be sent again
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    TooLarge:
      description: Body larger than the server's limit (serve --max-body)
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
  schemas:
    Error:
      type: object
      required: [error, field, detail]
      properties:
        error: {type: string, description: "what kind: invalid sweep, not found, conflict, ..."}
        field: {type: string, description: "where, e.g. grid.epsilon[2]; empty for the whole body"}
        detail: {type: string}
    Counts:
      type: object
      properties:
        queued: {type: integer}
        running: {type: integer}
        done: {type: integer}
        failed: {type: integer}
        cancelled: {type: integer}
    Health:
      type: object
      properties:
        status: {type: string, enum: [ok]}
        engine_version: {type: string}
        schema_version: {type: integer}
        db: {type: string}
        uptime_seconds: {type: number}
        workers: {type: integer}
        workers_busy: {type: integer}
        threads_per_run:
          type: integer
          description: the most threads a local run gets, the cores over the local workers (at least 1); absent with no local workers
        lease_seconds: {type: number}
        queue: {$ref: "#/components/schemas/Counts"}
    SweepCreated:
      type: object
      properties:
        id: {type: integer}
        name: {type: string}
        runs: {type: integer}
        reused: {type: integer}
        queued: {type: integer}
        distributions: {type: array, items: {type: string}}
        epsilon_J: {type: array, items: {type: number}}
        realizations: {type: integer}
        href: {type: string}
    SweepSummary:
      type: object
      properties:
        id: {type: integer}
        name: {type: string}
        state: {type: string, enum: [queued, running, done, failed, cancelled]}
        created_at: {type: number}
        finished_at: {type: number, nullable: true}
        total: {type: integer}
        counts: {$ref: "#/components/schemas/Counts"}
        reused: {type: integer}
        progress: {type: number, description: "0..1: done and failed runs, running runs by their own progress, over all runs (cancelled ones count as not carried out)"}
    SweepStatus:
      allOf:
        - {$ref: "#/components/schemas/SweepSummary"}
        - type: object
          properties:
            eta_seconds:
              type: number
              nullable: true
              description: work left at the pace of the runs done so far, over the workers busy with this sweep
            elapsed_seconds: {type: number}
            running: {type: array, items: {$ref: "#/components/schemas/RunBrief"}}
            failed:
              type: array
              items:
                type: object
                properties:
                  id: {type: integer}
                  error: {type: string}
                  attempts: {type: integer}
            spec: {type: object, description: the sweep as submitted, defaults filled in}
    RunBrief:
      type: object
      properties:
        id: {type: integer}
        state: {type: string, enum: [queued, running, done, failed, cancelled]}
        distribution: {type: string}
        epsilon_J: {type: number}
        realization: {type: integer}
        seed: {type: integer}
        attempts: {type: integer}
        progress: {type: number}
        eta_seconds: {type: number, nullable: true}
        worker: {type: string, nullable: true}
        reused_from: {type: integer, nullable: true}
        last_error: {type: string, nullable: true}
    RunDetail:
      allOf:
        - {$ref: "#/components/schemas/RunBrief"}
        - type: object
          properties:
            sweep_id: {type: integer}
            max_attempts: {type: integer}
            lease_owner: {type: string, nullable: true}
            lease_expires_at: {type: number, nullable: true}
            reused: {type: boolean}
            provenance:
              type: object
              properties:
                seed: {type: integer}
                param_hash: {type: string, description: "SHA-256 of (scene without its name, seed, engine version)"}
                engine_version: {type: string, nullable: true}
                host: {type: string, nullable: true}
                worker: {type: string, nullable: true}
                result_of_run: {type: integer, nullable: true}
            timings:
              type: object
              properties:
                queued_at: {type: number}
                started_at: {type: number, nullable: true}
                finished_at: {type: number, nullable: true}
                wall_seconds: {type: number, nullable: true}
                us_per_particle_step: {type: number, nullable: true}
                steps: {type: integer, nullable: true}
            result:
              type: object
              nullable: true
              properties:
                phi_initial: {type: number, description: φ of the inner box at t = 0 (result.json's phi.initial)}
                phi_initial_box: {type: number, description: "φ of the whole box at t = 0, sphere volume over box volume (result.json's phi.initial_whole_box); not the inner box's"}
                phi_final: {type: number, description: φ of the inner box at the end}
                z_final: {type: number}
                ke_final_translational_J: {type: number}
                ke_final_rotational_J: {type: number}
                sim_time_s: {type: number}
                settled: {type: boolean}
                dt_s: {type: number}
                radii: {type: object}
                limits: {type: object}
            scene: {type: object, description: the canonical scene of this run}
    MeanError:
      type: object
      description: Over a cell's done realizations; all null when there is none, std_error and std_dev null when there is one.
      properties:
        mean: {type: number, nullable: true}
        std_error: {type: number, nullable: true}
        std_dev: {type: number, nullable: true}
    SweepResults:
      type: object
      properties:
        sweep_id: {type: integer}
        name: {type: string}
        state: {type: string}
        final: {type: boolean, description: the sweep has ended; no more results will come}
        complete: {type: boolean, description: final, with every run done}
        total_runs: {type: integer}
        done_runs: {type: integer}
        units: {type: object}
        fit_model: {type: string}
        cells:
          type: array
          items:
            type: object
            properties:
              distribution: {type: string}
              epsilon_J: {type: number}
              n: {type: integer}
              settled: {type: integer, nullable: true, description: "of the n runs, those that met their settle criterion; null when none of the cell's done runs has a criterion (runs of fixed length, or none done yet)"}
              phi_final: {$ref: "#/components/schemas/MeanError"}
              z_final: {$ref: "#/components/schemas/MeanError"}
              phi_initial_mean: {type: number, nullable: true}
        fits:
          type: array
          items:
            type: object
            properties:
              distribution: {type: string}
              ok: {type: boolean}
              message: {type: string}
              points: {type: integer}
              distinct_epsilon: {type: integer}
              weighted: {type: boolean}
              final: {type: boolean}
              phi_max: {type: number, nullable: true}
              phi_max_err: {type: number, nullable: true}
              A: {type: number, nullable: true}
              A_err: {type: number, nullable: true}
              B_per_J: {type: number, nullable: true}
              B_err_per_J: {type: number, nullable: true}
              r_squared: {type: number, nullable: true}
              chi2_per_dof: {type: number, nullable: true}
    WireResult:
      type: object
      description: A worker's result; every number finite.
      required: [engine_version, host, worker, phi_initial, phi_initial_box, phi_final, z_final,
                 ke_final_translational_J, ke_final_rotational_J, sim_time_s, settled, steps, dt_s,
                 wall_seconds, us_per_particle_step, radii, limits, series, rdf]
      properties:
        engine_version: {type: string}
        host: {type: string}
        worker: {type: string}
        phi_initial: {type: number, description: φ of the inner box at t = 0}
        phi_initial_box: {type: number, description: "φ of the whole box at t = 0 (sphere volume over box volume); not the inner box's"}
        phi_final: {type: number, description: φ of the inner box at the end}
        z_final: {type: number}
        ke_final_translational_J: {type: number}
        ke_final_rotational_J: {type: number}
        sim_time_s: {type: number}
        settled: {type: boolean}
        steps: {type: integer}
        dt_s: {type: number}
        wall_seconds: {type: number}
        us_per_particle_step: {type: number}
        radii: {type: object}
        limits: {type: object}
        series:
          type: object
          properties:
            time_s: {type: array, items: {type: number}}
            phi: {type: array, items: {type: number}}
            z: {type: array, items: {type: number}}
            ke_translational_J: {type: array, items: {type: number}}
            ke_rotational_J: {type: array, items: {type: number}}
        rdf:
          type: object
          properties:
            r_m: {type: array, items: {type: number}}
            g_paper: {type: array, items: {type: number}}
            g_ideal: {type: array, items: {type: number}}
