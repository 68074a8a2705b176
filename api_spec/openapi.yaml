openapi: 3.1.0
info:
  title: orchard map service
  version: 0.1.0
  description: |
    Upload a LiDAR map of an orchard, let the service process it (ground,
    trees, semantics, rows, navigation graph) in a persistent job queue, and
    read the results: trees, rows, the navigation graph (JSON, compact,
    Nav2 Route Server GeoJSON), the occupancy map, the classified cloud, and
    route queries for one robot or a fleet.

    Coordinates in answers and route requests are in the map frame (metres;
    headings in radians counter-clockwise from +x). Errors are RFC 9457
    `application/problem+json` documents.

    Access: API keys (`Authorization: Bearer KEY` or `X-Api-Key: KEY`) with
    roles `manager` (upload, delete, re-process, replace trees, cancel) and
    `robot` / `dashboard` (read and plan routes), created with
    `orchard keys create --role ROLE`. A server without keys accepts
    loopback clients only.
servers:
  - url: http://127.0.0.1:8080
security:
  - bearer: []
  - apiKey: []
  - {}
paths:
  /v1/health:
    get:
      operationId: health
      summary: Liveness check.
      responses:
        '200':
          description: The service is up.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties:
                  status: { type: string, enum: [ok] }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /healthz:
    get:
      operationId: healthz
      summary: Liveness probe; 200 whenever the process serves.
      description: Needs no role (on a server without keys, loopback clients only, like every route).
      responses:
        '200':
          description: The process is alive.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties:
                  status: { type: string, enum: [ok] }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /readyz:
    get:
      operationId: readyz
      summary: Readiness probe; the database answers, its migrations are applied and the workers run.
      description: Needs no role (on a server without keys, loopback clients only, like every route).
      responses:
        '200':
          description: Ready to take uploads and process jobs.
          content:
            application/json:
              schema:
                type: object
                required: [status, checks]
                properties:
                  status: { type: string, enum: [ready] }
                  checks: { $ref: '#/components/schemas/ReadinessChecks' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
        '503':
          description: Not ready (starting, shutting down, or a check failed); `checks` says which and why.
          content:
            application/problem+json:
              schema:
                allOf:
                  - $ref: '#/components/schemas/Problem'
                  - type: object
                    required: [checks]
                    properties:
                      checks: { $ref: '#/components/schemas/ReadinessChecks' }
  /metrics:
    get:
      operationId: metrics
      summary: Prometheus metrics, text exposition format 0.0.4.
      description: |
        `orchard_http_requests_total` and `orchard_http_request_duration_seconds`
        (by `route`, `method`, `status` class), `orchard_queue_depth`,
        `orchard_jobs` (by `state`, read from the database),
        `orchard_workers_running`, `orchard_pipeline_stage_duration_seconds`
        (by `stage`) and `orchard_route_query_duration_seconds` (by `outcome`).
        Needs no role (on a server without keys, loopback clients only).
      responses:
        '200':
          description: Every metric.
          content:
            text/plain; version=0.0.4:
              schema: { type: string }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /v1/maps:
    get:
      operationId: listMaps
      summary: Maps, newest first.
      parameters:
        - { name: limit, in: query, schema: { type: integer, minimum: 1, maximum: 1000, default: 100 } }
        - { name: offset, in: query, schema: { type: integer, minimum: 0, default: 0 } }
      responses:
        '200':
          description: A page of maps.
          content:
            application/json:
              schema:
                type: object
                required: [maps, limit, offset]
                properties:
                  maps: { type: array, items: { $ref: '#/components/schemas/Map' } }
                  limit: { type: integer }
                  offset: { type: integer }
        '400': { $ref: '#/components/responses/BadRequest' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
    post:
      operationId: uploadMap
      summary: Upload a point cloud (PCD, LAS/LAZ or PLY) and queue its processing.
      description: |
        The body is streamed to disk, hashed (SHA-256), sniffed and validated
        before the answer. The same content uploaded again returns the
        existing map (200), as does a repeated `Idempotency-Key`.
      parameters:
        - { name: name, in: query, description: Display name (raw uploads)., schema: { type: string, maxLength: 255 } }
        - { name: metadata, in: query, description: A JSON object as a string (raw uploads)., schema: { type: string } }
        - { name: Idempotency-Key, in: header, description: Retry-safe uploads; reusing a key for other content is 422., schema: { type: string } }
      requestBody:
        required: true
        content:
          application/octet-stream:
            schema: { type: string, format: binary }
          multipart/form-data:
            schema:
              type: object
              required: [file]
              properties:
                file: { type: string, format: binary }
                name: { type: string }
                metadata: { type: string }
      responses:
        '202':
          description: Accepted; a processing job is queued.
          headers:
            Location: { description: The job., schema: { type: string } }
          content:
            application/json:
              schema: { $ref: '#/components/schemas/UploadAccepted' }
        '200':
          description: This content (or this Idempotency-Key) was uploaded before; the existing map.
          headers:
            Location: { description: The map's latest job., schema: { type: string } }
          content:
            application/json:
              schema: { $ref: '#/components/schemas/UploadAccepted' }
        '400': { $ref: '#/components/responses/BadRequest' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '413': { $ref: '#/components/responses/PayloadTooLarge' }
        '415': { $ref: '#/components/responses/UnsupportedMediaType' }
        '422': { $ref: '#/components/responses/Unprocessable' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
        '503': { $ref: '#/components/responses/Unavailable' }
  /v1/maps/{id}:
    parameters:
      - $ref: '#/components/parameters/MapId'
    get:
      operationId: getMap
      summary: A map, its versions and the counts of its current version.
      responses:
        '200':
          description: The map.
          content:
            application/json:
              schema: { $ref: '#/components/schemas/MapDetail' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
    delete:
      operationId: deleteMap
      summary: Delete a map, its versions, results and jobs (a running job is cancelled).
      responses:
        '204': { description: Deleted. }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /v1/maps/{id}/jobs:
    parameters:
      - $ref: '#/components/parameters/MapId'
    post:
      operationId: reprocessMap
      summary: Process the map again with other parameters.
      requestBody:
        required: false
        content:
          application/json:
            schema:
              type: object
              properties:
                params:
                  description: Pipeline parameters (`csf`, `semantic`, `rows`, `graph`, `user_trees`, `user_row_lines`); missing ones take their defaults.
                  type: object
      responses:
        '202':
          description: Queued.
          headers:
            Location: { description: The job., schema: { type: string } }
          content:
            application/json:
              schema: { $ref: '#/components/schemas/Job' }
        '400': { $ref: '#/components/responses/BadRequest' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '415': { $ref: '#/components/responses/UnsupportedMediaType' }
        '422': { $ref: '#/components/responses/Unprocessable' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
        '503': { $ref: '#/components/responses/Unavailable' }
  /v1/maps/{id}/trees:
    parameters:
      - $ref: '#/components/parameters/MapId'
    get:
      operationId: getTrees
      summary: Trees of the current version (3D boxes, map frame).
      parameters:
        - $ref: '#/components/parameters/IfNoneMatch'
      responses:
        '200':
          description: Trees.
          headers:
            ETag: { $ref: '#/components/headers/ETag' }
          content:
            application/json:
              schema:
                type: object
                required: [map_id, version, trees]
                properties:
                  map_id: { type: string }
                  version: { type: integer }
                  frame: { type: string }
                  detector: { type: string }
                  trees: { type: array, items: { $ref: '#/components/schemas/Tree' } }
        '304': { $ref: '#/components/responses/NotModified' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
    put:
      operationId: putTrees
      summary: Replace detection with the user's trees and rebuild rows and graph.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [trees]
              additionalProperties: false
              properties:
                trees:
                  type: array
                  minItems: 1
                  items:
                    type: object
                    required: [x, y]
                    additionalProperties: false
                    properties:
                      x: { type: number }
                      y: { type: number }
                      crown_diameter: { type: number, minimum: 0.2, maximum: 50, default: 2 }
      responses:
        '202':
          description: Queued.
          headers:
            Location: { description: The job., schema: { type: string } }
          content:
            application/json:
              schema: { $ref: '#/components/schemas/Job' }
        '400': { $ref: '#/components/responses/BadRequest' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '415': { $ref: '#/components/responses/UnsupportedMediaType' }
        '422': { $ref: '#/components/responses/Unprocessable' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
        '503': { $ref: '#/components/responses/Unavailable' }
  /v1/maps/{id}/rows:
    parameters:
      - $ref: '#/components/parameters/MapId'
    get:
      operationId: getRows
      summary: Tree rows and the corridors between them.
      parameters:
        - $ref: '#/components/parameters/IfNoneMatch'
      responses:
        '200':
          description: Rows.
          headers:
            ETag: { $ref: '#/components/headers/ETag' }
          content:
            application/json:
              schema:
                type: object
                required: [map_id, version, rows]
                properties:
                  map_id: { type: string }
                  version: { type: integer }
                  frame: { type: string }
                  direction: {}
                  spacing_m: {}
                  rows: { type: array, items: { type: object } }
                  corridors: {}
        '304': { $ref: '#/components/responses/NotModified' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /v1/maps/{id}/graph:
    parameters:
      - $ref: '#/components/parameters/MapId'
    get:
      operationId: getGraph
      summary: The navigation graph (full, or compact for robots on slow links).
      parameters:
        - $ref: '#/components/parameters/IfNoneMatch'
        - { name: form, in: query, schema: { type: string, enum: [full, compact], default: full } }
      responses:
        '200':
          description: The graph.
          headers:
            ETag: { $ref: '#/components/headers/ETag' }
          content:
            application/json:
              schema: { type: object }
        '304': { $ref: '#/components/responses/NotModified' }
        '400': { $ref: '#/components/responses/BadRequest' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /v1/maps/{id}/graph.geojson:
    parameters:
      - $ref: '#/components/parameters/MapId'
    get:
      operationId: getGraphGeojson
      summary: The navigation graph as Nav2 Route Server GeoJSON (map frame).
      parameters:
        - $ref: '#/components/parameters/IfNoneMatch'
      responses:
        '200':
          description: A GeoJSON FeatureCollection.
          headers:
            ETag: { $ref: '#/components/headers/ETag' }
          content:
            application/geo+json:
              schema:
                type: object
                required: [type, features]
                properties:
                  type: { type: string }
                  features: { type: array, items: { type: object } }
        '304': { $ref: '#/components/responses/NotModified' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /v1/maps/{id}/occupancy:
    parameters:
      - $ref: '#/components/parameters/MapId'
    get:
      operationId: getOccupancy
      summary: The occupancy map as ROS map_server PGM or its YAML.
      parameters:
        - $ref: '#/components/parameters/IfNoneMatch'
        - { name: format, in: query, schema: { type: string, enum: [pgm, yaml], default: pgm } }
      responses:
        '200':
          description: The occupancy map.
          headers:
            ETag: { $ref: '#/components/headers/ETag' }
          content:
            image/x-portable-graymap:
              schema: { type: string, format: binary }
            application/yaml:
              schema: { type: string }
        '304': { $ref: '#/components/responses/NotModified' }
        '400': { $ref: '#/components/responses/BadRequest' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /v1/maps/{id}/classified.las:
    parameters:
      - $ref: '#/components/parameters/MapId'
    get:
      operationId: getClassifiedLas
      summary: The cloud with ASPRS classes (2 ground, 5 tree, 1 other).
      parameters:
        - $ref: '#/components/parameters/IfNoneMatch'
      responses:
        '200':
          description: LAS file.
          headers:
            ETag: { $ref: '#/components/headers/ETag' }
          content:
            application/vnd.las:
              schema: { type: string, format: binary }
        '304': { $ref: '#/components/responses/NotModified' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /v1/maps/{id}/recording.rrd:
    parameters:
      - $ref: '#/components/parameters/MapId'
    get:
      operationId: getRecording
      summary: A Rerun recording of the current version (cloud by class, trees, rows, corridors, headlands, graph).
      description: >-
        Made on request from the version's files, for the Rerun viewer of rerun 0.36. Layers are entity
        paths a user can toggle: map/cloud/{ground,tree,other}, map/trees, map/rows, map/corridors,
        map/headlands, graph/nodes, graph/headings, graph/edges/{aisle,headland,turn}. Only builds with
        the `rerun` cargo feature make recordings; others answer 501.
      parameters:
        - $ref: '#/components/parameters/IfNoneMatch'
        - name: full
          in: query
          required: false
          description: The whole cloud instead of at most 500,000 points (every n-th point).
          schema: { type: boolean, default: false }
      responses:
        '200':
          description: The `.rrd` file.
          headers:
            ETag: { $ref: '#/components/headers/ETag' }
          content:
            application/octet-stream:
              schema: { type: string, format: binary }
        '304': { $ref: '#/components/responses/NotModified' }
        '400': { $ref: '#/components/responses/BadRequest' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
        '501':
          description: 'This build has no Rerun support (built without `--features rerun`).'
          content: { application/problem+json: { schema: { $ref: '#/components/schemas/Problem' } } }
  /v1/maps/{id}/routes:
    parameters:
      - $ref: '#/components/parameters/MapId'
    post:
      operationId: planRoute
      summary: One route from a start pose to a goal pose or a tree's side.
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: '#/components/schemas/RouteRequest' }
      responses:
        '200':
          description: The route.
          content:
            application/json:
              schema: { $ref: '#/components/schemas/Route' }
        '400': { $ref: '#/components/responses/BadRequest' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '415': { $ref: '#/components/responses/UnsupportedMediaType' }
        '422': { $ref: '#/components/responses/Unprocessable' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /v1/maps/{id}/routes/batch:
    parameters:
      - $ref: '#/components/parameters/MapId'
    post:
      operationId: planRoutes
      summary: Routes for many robots in one request, planned in parallel.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [queries]
              additionalProperties: false
              properties:
                queries:
                  type: array
                  minItems: 1
                  maxItems: 1000
                  items: { $ref: '#/components/schemas/RouteRequest' }
      responses:
        '200':
          description: One result per query, in order; failed queries carry `error`.
          content:
            application/json:
              schema:
                type: object
                required: [map_version, planned, results]
                properties:
                  map_version: { type: integer }
                  planned: { type: integer }
                  results:
                    type: array
                    items:
                      type: object
                      properties:
                        robot: { type: [string, 'null'] }
                        route: { $ref: '#/components/schemas/Route' }
                        error: { type: string }
                        status: { type: integer }
        '400': { $ref: '#/components/responses/BadRequest' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '415': { $ref: '#/components/responses/UnsupportedMediaType' }
        '422': { $ref: '#/components/responses/Unprocessable' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /v1/maps/{id}/fleet-plans:
    parameters:
      - $ref: '#/components/parameters/MapId'
    post:
      operationId: planFleet
      summary: Conflict-free timed plans for several robots at once.
      description: |
        Plans every robot jointly on the map's current graph (prioritised
        safe-interval planning over a space-time reservation table): no two
        robots closer than `separation_m`, no head-on meeting, one robot per
        turn area, no robot entering an aisle it cannot leave, no waiting
        inside a turn. Robots already moving (`moving`) are respected.
        Times are seconds from the request; poses are in the map frame.
        422 names the robots concerned (bad or unreachable goals, starts or
        final goals too close, more robots than the orchard holds, no plan,
        or no plan within the planner's time budget of 30 s).
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: '#/components/schemas/FleetRequest' }
      responses:
        '200':
          description: One plan per robot, in request order, and the fleet's totals.
          content:
            application/json:
              schema: { $ref: '#/components/schemas/FleetPlan' }
        '400': { $ref: '#/components/responses/BadRequest' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '415': { $ref: '#/components/responses/UnsupportedMediaType' }
        '422': { $ref: '#/components/responses/Unprocessable' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /v1/jobs/{id}:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      operationId: getJob
      summary: A job's state, stage, progress, timings and error.
      responses:
        '200':
          description: The job.
          content:
            application/json:
              schema: { $ref: '#/components/schemas/Job' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /v1/jobs/{id}/events:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      operationId: jobEvents
      summary: Server-sent events — `progress` on every change, then `done`; each data is a Job.
      responses:
        '200':
          description: An event stream.
          content:
            text/event-stream:
              schema: { type: string }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
  /v1/jobs/{id}/cancel:
    parameters:
      - $ref: '#/components/parameters/JobId'
    post:
      operationId: cancelJob
      summary: Cancel a job (a running one stops at its next stage boundary).
      responses:
        '200':
          description: The queued job is cancelled.
          content:
            application/json:
              schema: { $ref: '#/components/schemas/Job' }
        '202':
          description: The running job will stop at its next checkpoint.
          content:
            application/json:
              schema: { $ref: '#/components/schemas/Job' }
        '401': { $ref: '#/components/responses/Unauthorized' }
        '403': { $ref: '#/components/responses/Forbidden' }
        '404': { $ref: '#/components/responses/NotFound' }
        '409': { $ref: '#/components/responses/Conflict' }
        '429': { $ref: '#/components/responses/TooManyRequests' }
components:
  securitySchemes:
    bearer: { type: http, scheme: bearer }
    apiKey: { type: apiKey, in: header, name: X-Api-Key }
  parameters:
    MapId: { name: id, in: path, required: true, schema: { type: string } }
    JobId: { name: id, in: path, required: true, schema: { type: string } }
    IfNoneMatch: { name: If-None-Match, in: header, description: An ETag from an earlier answer; 304 if unchanged., schema: { type: string } }
  headers:
    ETag: { description: Strong validator of this document of this map version., schema: { type: string } }
  responses:
    NotModified:
      description: The client's copy (If-None-Match) is current.
      headers:
        ETag: { $ref: '#/components/headers/ETag' }
    BadRequest: { description: Malformed request., content: { application/problem+json: { schema: { $ref: '#/components/schemas/Problem' } } } }
    Unauthorized: { description: No or unknown API key., content: { application/problem+json: { schema: { $ref: '#/components/schemas/Problem' } } } }
    Forbidden: { description: The key's role may not do this, or a non-loopback client on a server without keys., content: { application/problem+json: { schema: { $ref: '#/components/schemas/Problem' } } } }
    NotFound: { description: No such map or job., content: { application/problem+json: { schema: { $ref: '#/components/schemas/Problem' } } } }
    Conflict: { description: The map has no processed version yet, already has a job running, or the job has ended., content: { application/problem+json: { schema: { $ref: '#/components/schemas/Problem' } } } }
    PayloadTooLarge: { description: The upload exceeds the configured limit., content: { application/problem+json: { schema: { $ref: '#/components/schemas/Problem' } } } }
    UnsupportedMediaType: { description: Not a PCD, LAS/LAZ or PLY file, or a body type the endpoint does not take., content: { application/problem+json: { schema: { $ref: '#/components/schemas/Problem' } } } }
    Unprocessable: { description: Well-formed but invalid (corrupt cloud, bad parameters, no route)., content: { application/problem+json: { schema: { $ref: '#/components/schemas/Problem' } } } }
    TooManyRequests:
      description: Rate limit reached.
      headers:
        Retry-After: { schema: { type: integer } }
      content: { application/problem+json: { schema: { $ref: '#/components/schemas/Problem' } } }
    Unavailable:
      description: The processing queue is full.
      headers:
        Retry-After: { schema: { type: integer } }
      content: { application/problem+json: { schema: { $ref: '#/components/schemas/Problem' } } }
  schemas:
    ReadinessChecks:
      type: object
      description: Each readiness check, `ok` or what failed.
      required: [database, migrations, workers]
      properties:
        database: { type: string }
        migrations: { type: string }
        workers: { type: string }
    Problem:
      type: object
      description: RFC 9457 problem details.
      required: [type, title, status, detail]
      properties:
        type: { type: string }
        title: { type: string }
        status: { type: integer }
        detail: { type: string }
    Map:
      type: object
      required: [id, name, sha256, size_bytes, format, metadata, created_at]
      properties:
        id: { type: string }
        name: { type: string }
        sha256: { type: string }
        size_bytes: { type: integer }
        format: { type: string, enum: [pcd, las, ply] }
        metadata: { type: object }
        current_version: { type: [integer, 'null'] }
        latest_job_id: { type: [string, 'null'] }
        created_at: { type: string }
    MapDetail:
      allOf:
        - $ref: '#/components/schemas/Map'
        - type: object
          required: [versions]
          properties:
            versions: { type: array, items: { type: object } }
            counts: { type: object }
    UploadAccepted:
      type: object
      required: [map_id, job_id, duplicate, map]
      properties:
        map_id: { type: string }
        job_id: { type: string }
        duplicate: { type: boolean }
        map: { $ref: '#/components/schemas/Map' }
    Job:
      type: object
      required: [id, map_id, state, progress, attempts, created_at]
      properties:
        id: { type: string }
        map_id: { type: string }
        state: { type: string, enum: [queued, running, succeeded, failed, cancelled] }
        stage: { type: [string, 'null'] }
        progress: { type: number, minimum: 0, maximum: 1 }
        timings: { type: array, items: { type: object, properties: { stage: { type: string }, seconds: { type: number } } } }
        error: { type: [string, 'null'] }
        cancel_requested: { type: boolean }
        attempts: { type: integer }
        version: { type: [integer, 'null'] }
        params: { type: object }
        created_at: { type: string }
        started_at: { type: [string, 'null'] }
        finished_at: { type: [string, 'null'] }
    Tree:
      type: object
      required: [id, centre, min, max, score, height, crown_diameter]
      properties:
        id: { type: integer }
        centre: { type: array, items: { type: number }, minItems: 3, maxItems: 3 }
        min: { type: array, items: { type: number }, minItems: 3, maxItems: 3 }
        max: { type: array, items: { type: number }, minItems: 3, maxItems: 3 }
        score: { type: number }
        height: { type: number }
        crown_diameter: { type: number }
        row_id: { type: [integer, 'null'] }
    Pose:
      type: object
      required: [x, y, heading]
      additionalProperties: false
      properties:
        x: { type: number }
        y: { type: number }
        heading: { type: number, description: Radians, counter-clockwise from +x. }
    RouteRequest:
      type: object
      required: [start, goal]
      additionalProperties: false
      properties:
        robot: { type: string }
        start: { $ref: '#/components/schemas/Pose' }
        goal:
          type: object
          additionalProperties: false
          properties:
            pose: { $ref: '#/components/schemas/Pose' }
            tree:
              type: object
              required: [tree_id, side]
              additionalProperties: false
              properties:
                tree_id: { type: integer, minimum: 0 }
                side: { type: string, enum: [left, right] }
        vehicle: { type: string, enum: [differential_drive, ackermann] }
    FleetGoal:
      type: object
      additionalProperties: false
      description: Exactly one of `pose` or `tree`.
      properties:
        pose: { $ref: '#/components/schemas/Pose' }
        tree:
          type: object
          required: [tree_id, side]
          additionalProperties: false
          properties:
            tree_id: { type: integer, minimum: 0 }
            side: { type: string, enum: [left, right] }
    TimedPose:
      type: object
      required: [x, y, heading, t]
      additionalProperties: false
      properties:
        x: { type: number }
        y: { type: number }
        heading: { type: number }
        t: { type: number, description: Seconds from the request. }
    FleetRequest:
      type: object
      required: [robots]
      additionalProperties: false
      properties:
        robots:
          type: array
          minItems: 1
          maxItems: 500
          items:
            type: object
            required: [id, start]
            additionalProperties: false
            properties:
              id: { type: string }
              start: { $ref: '#/components/schemas/Pose' }
              goal: { $ref: '#/components/schemas/FleetGoal' }
              goals: { type: array, maxItems: 64, items: { $ref: '#/components/schemas/FleetGoal' } }
              speed_mps: { type: number, exclusiveMinimum: 0 }
              earliest_start_s: { type: number, minimum: 0 }
              dwell_s: { type: number, minimum: 0 }
        moving:
          type: array
          maxItems: 500
          items:
            type: object
            required: [robot, path]
            additionalProperties: false
            properties:
              robot: { type: string }
              path: { type: array, minItems: 1, items: { $ref: '#/components/schemas/TimedPose' } }
        vehicle: { type: string, enum: [differential_drive, ackermann] }
    FleetPlan:
      type: object
      required: [map_version, frame, separation_m, makespan_s, sum_of_times_s, total_wait_s, lower_bound_makespan_s, lower_bound_sum_s, makespan_ratio, attempts, first_makespan_s, improve_rounds, order, plans]
      properties:
        map_version: { type: integer }
        frame: { type: string }
        separation_m: { type: number }
        makespan_s: { type: number }
        sum_of_times_s: { type: number }
        total_wait_s: { type: number }
        lower_bound_makespan_s: { type: number }
        lower_bound_sum_s: { type: number }
        makespan_ratio: { type: number }
        attempts: { type: integer }
        first_makespan_s:
          type: number
          description: Makespan of the first conflict-free plan found, before the rounds that lower it.
        improve_rounds:
          type: integer
          description: Rounds kept that lowered the makespan (the robot arriving last planned again first, with the robots in its way).
        order: { type: array, items: { type: string } }
        plans:
          type: array
          items:
            type: object
            required: [robot, path, waits, goal_arrivals_s, arrival_s, total_time_s, wait_s, length_m, independent_s]
            properties:
              robot: { type: string }
              path: { type: array, items: { $ref: '#/components/schemas/TimedPose' } }
              waits:
                type: array
                items:
                  type: object
                  required: [x, y, heading, from_s, until_s]
                  properties:
                    x: { type: number }
                    y: { type: number }
                    heading: { type: number }
                    from_s: { type: number }
                    until_s: { type: number }
              goal_arrivals_s: { type: array, items: { type: number } }
              arrival_s: { type: number }
              total_time_s: { type: number }
              wait_s: { type: number }
              length_m: { type: number }
              independent_s: { type: number }
    Route:
      type: object
      required: [frame, length_m, time_s, poses, node_ids, edge_ids, map_version]
      properties:
        frame: { type: string }
        length_m: { type: number }
        time_s: { type: number }
        poses: { type: array, items: { $ref: '#/components/schemas/Pose' } }
        node_ids: { type: array, items: { type: integer } }
        edge_ids: { type: array, items: { type: integer } }
        map_version: { type: integer }
        robot: { type: string }
