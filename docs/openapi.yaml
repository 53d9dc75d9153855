openapi: 3.1.0
info:
  title: cagebind REST API
  version: 0.1.0
  summary: Precompute cage-based deformation weights (mean value, Green, harmonic and interior-distance mean value coordinates).
  description: |
    Conventions
    - Every resource lives under /v1; ids of content are "sha256:<64 hex>" of
      the stored bytes (meshes, cages) or of the binding inputs (bindings), and
      double as ETags (quoted); If-None-Match answers 304. Job ids are
      "job-<24 hex>".
    - Errors are RFC 9457 problem objects (application/problem+json) with
      type "urn:cagebind:problem:<slug>", title, status, detail, instance
      (the request path) and request_id (also sent as X-Request-Id). Every
      4xx and 5xx answer is one.
    - Long work is asynchronous: POST /v1/bindings answers 202 Accepted with
      Location /v1/jobs/{id}; poll the job (Retry-After follows its eta_s,
      1 to 30 s); POST /v1/jobs/{id}:cancel cancels it; DELETE
      /v1/jobs/{id} removes a finished job's record.
    - A binding id is sha256 over the model's geometry id (its positions bit
      for bit), the cage's (positions and polygons as uploaded), method,
      precision, canonical params and weights_version (docs/formats.md): the
      same geometry uploaded as another file or format binds once. Posting the
      same binding again returns the queued or running job (202), or, once a
      binding exists, 303 See Other with Location /v1/bindings/{id}. A failed
      or canceled job is retried by posting again (new job, 202).
    - References to unknown meshes or cages in a request body are 422 naming
      the field; unknown ids in the path are 404.
    - Limits (daemon flags): --max-body (413), --max-vertices and
      --max-cage-vertices (422 too-large), --max-queue (429 with
      Retry-After), --max-deform (413 deform-too-large); at POST
      /v1/bindings, before a job is queued, the weights' bytes (points x
      columns x 4 for fp32, 8 for fp64) over the data directory's free
      space (507 insufficient-storage) or --max-weights (413
      weights-too-large, default half that space), harmonic's working
      memory over --max-memory (413 memory-too-large). Unknown routes 404,
      wrong methods 405 with Allow, malformed JSON 400 naming line, column
      and byte.
    - Deleting a mesh or cage that a binding or an unfinished job uses is 409;
      delete the bindings first (DELETE /v1/bindings/{id}).
    - The CPU engine computes in fp64 whatever the requested precision; an
      OpenCL engine computes in the requested precision. Weights are stored
      in the binding's precision (f32 for fp32, f64 for fp64; bindings
      stored before that keep f64) and converted on download.
    - Every operation refuses a query parameter it does not declare with 400
      (type urn:cagebind:problem:unknown-parameter, the detail naming it).
    - Access: a daemon started with --tokens FILE needs "Authorization:
      Bearer TOKEN" on every operation except /livez, /readyz and /ui
      (401 unauthorized with WWW-Authenticate: Bearer otherwise); /metrics
      needs an admin token (403 forbidden for a user). Without --tokens
      the daemon serves loopback only and every client is the admin.
    - Tenants: every mesh, cage, binding and job belongs to the tenant that
      made it, and another tenant gets 404 for it on every operation, as
      for an id that does not exist (422 unknown-reference in a bind
      request); listings hold a tenant's own. An admin sees everything.
      Content another tenant stored is new to this one: its first upload
      is 201, and a bind that exists only for another tenant answers 202
      with a job of this tenant's own (already succeeded), never 303.
    - Quotas (per tenant, from the token file): the bytes of what it
      references, each object in full (507 quota-exceeded, at uploads and
      at POST /v1/bindings for the weights' bytes), and its queued plus
      running jobs (429 quota-exceeded with Retry-After). Each tenant's
      jobs wait in a queue of their own, served in turn. GET /v1/usage
      shows the figures.
servers:
  - url: http://127.0.0.1:8080
# A bearer token when the daemon runs with --tokens; none without.
security:
  - bearer: []
  - {}
paths:
  /livez:
    get:
      operationId: getLivez
      security: []
      summary: Liveness (the process answers).
      responses:
        "200":
          description: Alive
          content:
            application/json:
              schema: {type: object, required: [status], properties: {status: {const: ok}}}
        "400": {$ref: "#/components/responses/Problem"}
  /readyz:
    get:
      operationId: getReadyz
      security: []
      summary: Readiness (workers created and warmed up; queued jobs recovered).
      responses:
        "200":
          description: Ready
          content:
            application/json:
              schema:
                type: object
                required: [status, ready, engine, fallback]
                properties:
                  status: {const: ready}
                  ready: {const: true}
                  engine: {type: string, description: 'what binds run on: "opencl-fp32 on <device>" or "cpu"'}
                  fallback: {type: boolean, description: the CPU runs although OpenCL was asked for (--engine opencl, or auto on a host with a device)}
                  fallback_reason: {type: string, description: why, when fallback is true}
                  auth: {enum: [tokens, loopback, insecure], description: 'how clients are told apart: bearer tokens (--tokens), none on a loopback address, or none by --insecure-no-auth'}
                  warning: {type: string, description: present when auth is insecure}
        "400": {$ref: "#/components/responses/Problem"}
        "503":
          description: Not ready yet (Retry-After 1)
          headers:
            Retry-After: {schema: {type: string}}
          content:
            application/problem+json: {schema: {$ref: "#/components/schemas/Problem"}}
  /metrics:
    get:
      operationId: getMetrics
      summary: Prometheus text exposition.
      description: |
        cagebind_http_requests_total{route,status}, cagebind_job_duration_seconds
        (histogram), cagebind_jobs_total{state}, cagebind_queue_length,
        cagebind_store_bytes, cagebind_weights_cache_*, cagebind_ready and
        cagebind_engine_info{engine,fallback}.
      responses:
        "200": {description: Metrics, content: {text/plain: {schema: {type: string}}}}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Problem"}
  /v1/usage:
    get:
      operationId: getUsage
      summary: What each tenant references and runs.
      description: |
        An admin gets every tenant of the token file and of the store; a
        user only itself. bytes counts every blob the tenant references
        (meshes, cages, weights) in full, shared with another tenant or not.
      responses:
        "200":
          description: Usage per tenant
          content:
            application/json:
              schema:
                type: object
                required: [tenants]
                properties:
                  tenants: {type: array, items: {$ref: "#/components/schemas/Usage"}}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /v1/openapi.yaml:
    get:
      operationId: getOpenapi
      summary: This document.
      responses:
        "200": {description: The OpenAPI document, content: {application/yaml: {schema: {type: string}}}}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
  /v1/devices:
    get:
      operationId: getDevices
      summary: Compute devices this daemon can use.
      responses:
        "200":
          description: Devices
          content:
            application/json:
              schema:
                type: object
                required: [devices, engine, workers, version]
                properties:
                  devices: {type: array, items: {type: object}}
                  engine: {type: string, enum: [auto, cpu, opencl]}
                  workers: {type: integer}
                  version: {type: string}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /ui:
    get:
      operationId: getViewerRedirect
      tags: [ui]
      summary: 308 to /ui/ (the page's relative links need the slash), with the same query.
      parameters:
        - {$ref: "#/components/parameters/uiBinding"}
        - {$ref: "#/components/parameters/uiCompare"}
        - {$ref: "#/components/parameters/uiJob"}
        - {$ref: "#/components/parameters/uiTest"}
      responses:
        "308":
          description: Permanent redirect to /ui/
          headers:
            Location: {required: true, schema: {type: string}}
        "400": {$ref: "#/components/responses/Problem"}
  /ui/:
    get:
      operationId: getViewer
      tags: [ui]
      summary: The web viewer (docs/ui.md), an HTML page over this API.
      description: |
        The page and its scripts are embedded in the daemon at build time
        (three.js r111 from Debian's libjs-three); nothing is loaded from
        elsewhere (Content-Security-Policy default-src 'self'). The query
        is read by the page, not the server: binding=ID opens a binding,
        compare=ID1,ID2 two of the same mesh side by side, job=ID follows a
        job's progress, test=1 exposes window.__cagebind for browser tests.
        ETag and Cache-Control: no-cache (revalidated, 304 when unchanged).
      parameters:
        - {$ref: "#/components/parameters/uiBinding"}
        - {$ref: "#/components/parameters/uiCompare"}
        - {$ref: "#/components/parameters/uiJob"}
        - {$ref: "#/components/parameters/uiTest"}
      responses:
        "200":
          description: index.html
          headers:
            ETag: {required: true, schema: {type: string}}
          content: {text/html: {schema: {type: string}}}
        "304": {description: Not modified (If-None-Match)}
        "400": {$ref: "#/components/responses/Problem"}
  /ui/{file}:
    parameters:
      - name: file
        in: path
        required: true
        description: one of the viewer's files; any other name is 404 (no file system path is ever read)
        schema: {type: string, enum: [index.html, app.js, style.css, three.min.js, OrbitControls.js]}
    get:
      operationId: getViewerFile
      tags: [ui]
      summary: A file of the web viewer, with its Content-Type and ETag.
      responses:
        "200":
          description: The file
          headers:
            ETag: {required: true, schema: {type: string}}
          content:
            text/html: {schema: {type: string}}
            text/javascript: {schema: {type: string}}
            text/css: {schema: {type: string}}
        "304": {description: Not modified (If-None-Match)}
        "400": {$ref: "#/components/responses/Problem"}
        "404": {$ref: "#/components/responses/Problem"}
  /v1/meshes:
    post:
      operationId: createMesh
      summary: Upload a model mesh (OBJ, OFF, PLY, STL, glTF 2.0).
      description: |
        The body is the file. Its format comes from ?format=, else from the
        Content-Type (model/obj, model/x-off, application/ply, model/stl,
        model/gltf-binary, model/gltf+json; the x-/vnd. variants such as
        application/x-ply, model/x-stl or application/vnd.ms-pki.stl too),
        else, for application/octet-stream or any other type, it is sniffed
        from the bytes (a GLB by its "glTF" magic, a .gltf as a JSON object
        with "asset"); a body no reader recognises is 415. A glTF is a .glb
        or a .gltf whose buffers are base64 data: URIs (an external file is
        422); the first primitive of its first mesh is read, in the mesh's
        local space (node transforms are not applied), mode TRIANGLES only. Bytes that do not parse in the format are 422
        mesh-parse, a mesh without a triangle 422 mesh-empty. The same
        bytes again answer 200 with the same id. A body sent with
        Content-Encoding: zstd or gzip is decoded first, the decoded size
        counting against --max-body; any other encoding is 415 with
        Accept-Encoding: zstd, gzip.
      parameters:
        - {$ref: "#/components/parameters/format"}
      requestBody:
        $ref: "#/components/requestBodies/MeshFile"
      responses:
        "200": {$ref: "#/components/responses/MeshCreated"}
        "201": {$ref: "#/components/responses/MeshCreated"}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "413": {$ref: "#/components/responses/Problem"}
        "415": {$ref: "#/components/responses/Problem"}
        "422": {$ref: "#/components/responses/Problem"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}
    get:
      operationId: listMeshes
      summary: Meshes in upload order, paginated.
      parameters:
        - {$ref: "#/components/parameters/limit"}
        - {name: after, in: query, description: a mesh id; list the meshes uploaded after it (400 when there is none), schema: {$ref: "#/components/schemas/ContentId"}}
      responses:
        "200":
          description: "{meshes: [Object], next: URL or null}; also a Link rel=next header."
          content:
            application/json:
              schema:
                type: object
                required: [meshes, next]
                properties:
                  meshes: {type: array, items: {$ref: "#/components/schemas/Object"}}
                  next: {type: [string, "null"]}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /v1/meshes/{id}:
    parameters:
      - {$ref: "#/components/parameters/id"}
    get:
      operationId: getMesh
      summary: Mesh summary, or the stored bytes with ?download=1.
      description: |
        download=1 answers the file as uploaded, under the Content-Type it
        was uploaded with when that names its format, else the format's
        own type (model/obj, model/x-off, application/ply, model/stl,
        model/gltf-binary, model/gltf+json).
      parameters:
        - {$ref: "#/components/parameters/download"}
      responses:
        "200": {$ref: "#/components/responses/ObjectOrFile"}
        "304": {description: Not modified (If-None-Match)}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
    head:
      operationId: headMesh
      summary: Existence and ETag of a mesh.
      parameters:
        - {$ref: "#/components/parameters/download"}
      responses:
        "200": {description: Exists}
        "304": {description: Not modified}
        "400": {description: Bad query parameter (no body)}
        "404": {description: Absent (no body)}
    delete:
      operationId: deleteMesh
      summary: Delete a mesh nothing refers to.
      description: |
        204 once deleted; afterwards GET, HEAD and DELETE of the id are 404.
        A mesh that a binding or an unfinished job uses is 409 (in-use,
        naming the user) and stays.
      responses:
        "204": {description: Deleted}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
        "409": {$ref: "#/components/responses/Problem"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}
  /v1/meshes/{id}/geometry:
    parameters:
      - {$ref: "#/components/parameters/id"}
    get:
      operationId: getMeshGeometry
      summary: The mesh's positions and triangles as JSON arrays, what a viewer draws.
      description: |
        {"id", "kind": "mesh", "vertices": N, "triangles": T, "positions":
        [x0, y0, z0, x1, ...] (3 N reals, 17 significant digits, so they read
        back bit for bit), "indices": [a0, b0, c0, ...] (3 T, from 0)}. The
        vertices are the rows of the mesh's bindings' weights, in order;
        polygons come triangulated as binds use them. ETag "ID;geometry".
      responses:
        "200":
          description: Geometry
          headers:
            ETag: {required: true, schema: {type: string}}
          content: {application/json: {schema: {$ref: "#/components/schemas/Geometry"}}}
        "304": {description: Not modified (If-None-Match)}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
  /v1/cages:
    post:
      operationId: createCage
      summary: Upload a cage; it is validated (closed, manifold, oriented, no self-intersections).
      description: |
        Body and formats as for POST /v1/meshes. A refused cage answers 422
        with type urn:cagebind:problem:cage-refused, "reasons" (array of
        strings) and "report" (the full validation report). An inverted but
        otherwise valid cage is accepted and flipped (report.flipped).
      parameters:
        - {$ref: "#/components/parameters/format"}
      requestBody:
        $ref: "#/components/requestBodies/MeshFile"
      responses:
        "200": {$ref: "#/components/responses/CageCreated"}
        "201": {$ref: "#/components/responses/CageCreated"}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "413": {$ref: "#/components/responses/Problem"}
        "415": {$ref: "#/components/responses/Problem"}
        "422": {$ref: "#/components/responses/Problem"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}
    get:
      operationId: listCages
      summary: Cages in upload order, paginated.
      parameters:
        - {$ref: "#/components/parameters/limit"}
        - {name: after, in: query, description: a cage id; list the cages uploaded after it (400 when there is none), schema: {$ref: "#/components/schemas/ContentId"}}
      responses:
        "200":
          description: "{cages: [Object], next: URL or null}; also a Link rel=next header."
          content:
            application/json:
              schema:
                type: object
                required: [cages, next]
                properties:
                  cages: {type: array, items: {$ref: "#/components/schemas/Object"}}
                  next: {type: [string, "null"]}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /v1/cages/{id}:
    parameters:
      - {$ref: "#/components/parameters/id"}
    get:
      operationId: getCage
      summary: Cage summary with its validation report, or the stored bytes with ?download=1.
      parameters:
        - {$ref: "#/components/parameters/download"}
      responses:
        "200": {$ref: "#/components/responses/ObjectOrFile"}
        "304": {description: Not modified}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
    head:
      operationId: headCage
      summary: Existence and ETag of a cage.
      parameters:
        - {$ref: "#/components/parameters/download"}
      responses:
        "200": {description: Exists}
        "304": {description: Not modified}
        "400": {description: Bad query parameter (no body)}
        "404": {description: Absent (no body)}
    delete:
      operationId: deleteCage
      summary: Delete a cage nothing refers to.
      description: |
        204 once deleted; afterwards GET, HEAD and DELETE of the id are 404.
        A cage that a binding or an unfinished job uses is 409 and stays.
      responses:
        "204": {description: Deleted}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
        "409": {$ref: "#/components/responses/Problem"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}
  /v1/cages/{id}/geometry:
    parameters:
      - {$ref: "#/components/parameters/id"}
    get:
      operationId: getCageGeometry
      summary: The cage's positions and triangles as JSON arrays, what a viewer draws.
      description: |
        {"id", "kind": "cage", "vertices": N, "triangles": T, "positions":
        [x0, y0, z0, x1, ...] (3 N reals, 17 significant digits, so they read
        back bit for bit), "indices": [a0, b0, c0, ...] (3 T, from 0)}. The
        vertices are the rows of the mesh's bindings' weights, in order;
        polygons come triangulated as binds use them. ETag "ID;geometry".
      responses:
        "200":
          description: Geometry
          headers:
            ETag: {required: true, schema: {type: string}}
          content: {application/json: {schema: {$ref: "#/components/schemas/Geometry"}}}
        "304": {description: Not modified (If-None-Match)}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
  /v1/bindings:
    post:
      operationId: createBinding
      summary: Bind a mesh to a cage (asynchronous).
      description: |
        The body names the uploaded mesh and cage, the method, the precision
        and the method's parameters; params is tied to method (the
        discriminator) and validated strictly: an unknown key or a bad value
        is 422 (unknown-parameter / bad-parameter) naming params.<key>; an
        unknown field, a missing one or a wrong JSON type is 400. For
        harmonic and imvc the stored params (and the binding id) have every
        default filled in, so {} and the explicit defaults are the same
        binding. harmonic (Joshi et al. 2007, regular grid) runs on the
        OpenCL device when there is one, else, or for solver cg, on the
        CPU; the job's device says which.
        The body must be sent as application/json: any other Content-Type,
        or none, is 415 (unsupported-media-type), so that no HTML form on
        another site can submit jobs.
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/BindRequest"}
      responses:
        "202":
          description: Job queued (or the same job already queued/running).
          headers:
            Location: {required: true, schema: {type: string}, description: "/v1/jobs/{id}"}
            Retry-After: {required: true, schema: {type: string}}
          content: {application/json: {schema: {$ref: "#/components/schemas/Job"}}}
          links:
            GetJob: {operationId: getJob, parameters: {id: "$response.body#/id"}}
            ListJobsAfter: {operationId: listJobs, parameters: {after: "$response.body#/id"}}
        "303":
          description: The binding exists; Location /v1/bindings/{id}.
          headers:
            Location: {required: true, schema: {type: string}}
          content:
            application/json:
              schema:
                type: object
                required: [binding, job]
                properties:
                  binding: {$ref: "#/components/schemas/ContentId"}
                  job: {oneOf: [{$ref: "#/components/schemas/Job"}, {type: "null"}]}
          links:
            GetBinding: {operationId: getBinding, parameters: {id: "$response.body#/binding"}}
            GetWeights: {operationId: getWeights, parameters: {id: "$response.body#/binding"}}
            HeadWeights: {operationId: headWeights, parameters: {id: "$response.body#/binding"}}
            Deform: {operationId: deformBinding, parameters: {id: "$response.body#/binding"}}
            DeleteBinding: {operationId: deleteBinding, parameters: {id: "$response.body#/binding"}}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "413": {$ref: "#/components/responses/Problem"}
        "415": {$ref: "#/components/responses/Problem"}
        "422": {$ref: "#/components/responses/Problem"}
        "507":
          description: The binding's weights would not fit in the data directory's free space (insufficient-storage).
          content:
            application/problem+json: {schema: {$ref: "#/components/schemas/Problem"}}
        "429":
          description: Too many queued jobs (--max-queue); Retry-After says when to try again.
          headers:
            Retry-After: {required: true, schema: {type: string}}
          content:
            application/problem+json: {schema: {$ref: "#/components/schemas/Problem"}}
    get:
      operationId: listBindings
      summary: Bindings in creation order, paginated, optionally filtered.
      parameters:
        - {$ref: "#/components/parameters/limit"}
        - {name: after, in: query, description: a binding id; list the bindings created after it (400 when there is none), schema: {$ref: "#/components/schemas/ContentId"}}
        - {name: mesh, in: query, description: only the bindings of this mesh, schema: {$ref: "#/components/schemas/ContentId"}}
        - {name: cage, in: query, description: only the bindings of this cage, schema: {$ref: "#/components/schemas/ContentId"}}
        - {name: method, in: query, description: only the bindings of this method, schema: {$ref: "#/components/schemas/Method"}}
      responses:
        "200":
          description: "{bindings: [Binding], next: URL or null}; also a Link rel=next header."
          content:
            application/json:
              schema:
                type: object
                required: [bindings, next]
                properties:
                  bindings: {type: array, items: {$ref: "#/components/schemas/Binding"}}
                  next: {type: [string, "null"]}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /v1/bindings/{id}:
    parameters:
      - {$ref: "#/components/parameters/id"}
    get:
      operationId: getBinding
      summary: Binding metadata and its rest-pose quality report.
      responses:
        "200":
          description: Binding
          headers:
            ETag: {required: true, schema: {type: string}}
          content: {application/json: {schema: {$ref: "#/components/schemas/Binding"}}}
          links:
            GetWeights: {operationId: getWeights, parameters: {id: "$response.body#/id"}}
            HeadWeights: {operationId: headWeights, parameters: {id: "$response.body#/id"}}
            Deform: {operationId: deformBinding, parameters: {id: "$response.body#/id"}}
            GetSidecar: {operationId: getSidecar, parameters: {id: "$response.body#/id"}}
            GetMesh: {operationId: getMesh, parameters: {id: "$response.body#/mesh"}}
            GetCage: {operationId: getCage, parameters: {id: "$response.body#/cage"}}
            GetJob: {operationId: getJob, parameters: {id: "$response.body#/job"}}
            DeleteBinding: {operationId: deleteBinding, parameters: {id: "$response.body#/id"}}
        "304": {description: Not modified}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
    delete:
      operationId: deleteBinding
      summary: Delete a binding and its weights (then its mesh and cage can be deleted).
      description: 204 once deleted; afterwards every route under /v1/bindings/{id} is 404.
      responses:
        "204": {description: Deleted}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}
  /v1/bindings/{id}/sidecar:
    parameters:
      - {$ref: "#/components/parameters/id"}
    get:
      operationId: getSidecar
      summary: The binding's sidecar JSON, the document `cagebind bind` writes next to a local weight file.
      description: |
        The same document as a local bind's sidecar (docs/formats.md), plus
        "binding" (the id) and without "server" (a client adds the URL it
        used). It holds the cage as bound (its vertices and the triangles
        actually used) and, for Green, the per-triangle stretch factors a
        client needs to apply the weights itself.
      responses:
        "200":
          description: Sidecar
          content: {application/json: {schema: {$ref: "#/components/schemas/Sidecar"}}}
        "304": {description: Not modified}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
  /v1/bindings/{id}/weights:
    parameters:
      - {$ref: "#/components/parameters/id"}
    get:
      operationId: getWeights
      summary: The weights as a NumPy .npy (N x columns), streamed.
      description: |
        Stored as f64; dtype=f32 converts while streaming. part=phi gives the
        first C columns, part=psi the F Green psi columns (422 for affine
        methods). With Accept-Encoding: zstd the body is zstd-compressed
        while streaming (Content-Encoding: zstd, chunked); otherwise
        Content-Length is exact. X-Uncompressed-Length gives the .npy size.
        gzip is offered as well as zstd. Range: bytes=... on the
        identity encoding answers 206 with Content-Range (a multi-GB
        download resumes where it stopped), an unsatisfiable range 416;
        the answer carries Accept-Ranges: bytes and Last-Modified. A Range
        header that is not a bytes range is ignored (200), as RFC 9110 asks.
      parameters:
        - {$ref: "#/components/parameters/dtype"}
        - {$ref: "#/components/parameters/part"}
        - {$ref: "#/components/parameters/range"}
      responses:
        "200":
          description: .npy
          headers:
            ETag: {required: true, schema: {type: string}}
            X-Uncompressed-Length: {required: true, schema: {type: string, pattern: "^[0-9]+$"}}
            Accept-Ranges: {schema: {const: bytes}, description: sent on every download}
            Last-Modified: {schema: {type: string}, description: sent on every download}
          content: {application/x-npy: {schema: {type: string, format: binary}}}
        "206":
          description: The requested byte range of the identity-encoded .npy.
          headers:
            Content-Range: {required: true, schema: {type: string, pattern: "^bytes [0-9]+-[0-9]+/[0-9]+$"}}
          content: {application/x-npy: {schema: {type: string, format: binary}}}
        "304": {description: Not modified}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
        "416":
          description: Range not satisfiable; Content-Range bytes */LENGTH.
          content:
            application/problem+json: {schema: {$ref: "#/components/schemas/Problem"}}
        "422": {$ref: "#/components/responses/Problem"}
    head:
      operationId: headWeights
      summary: The headers of the weights download (Content-Length, ETag, X-Uncompressed-Length), no body.
      description: |
        Same parameters and headers as GET, so a client can size its buffer
        or check its copy (If-None-Match: 304) before downloading.
      parameters:
        - {$ref: "#/components/parameters/dtype"}
        - {$ref: "#/components/parameters/part"}
        - {$ref: "#/components/parameters/range"}
      responses:
        "200":
          description: Headers of the .npy
          headers:
            ETag: {required: true, schema: {type: string}}
            X-Uncompressed-Length: {required: true, schema: {type: string, pattern: "^[0-9]+$"}}
        "206": {description: Headers of the range}
        "304": {description: Not modified}
        "400": {description: Bad parameter (no body)}
        "404": {description: Absent (no body)}
        "416": {description: Range not satisfiable (no body)}
        "422": {description: part=psi of a binding without psi columns (no body)}
  /v1/bindings/{id}/deform:
    parameters:
      - {$ref: "#/components/parameters/id"}
    post:
      operationId: deformBinding
      summary: Deform the bound mesh with deformed cages (synchronous).
      description: |
        The body is a deformed cage (OBJ/OFF/PLY/STL/glTF with the cage's
        vertex count; only positions are used) or a .npy of shape (C, 3) or
        (F, C, 3). The answer is the deformed mesh in
        ?format=obj|off|ply|gltf|glb (default: the mesh's upload format, OBJ
        for STL). A glTF mesh answered as glTF is the uploaded file with the
        POSITION accessor's values (as floats) and its min / max replaced and
        the NORMAL attribute recomputed, every other byte passed through
        (.gltf and .glb convert into each other); another mesh as glTF is a
        new file of its triangles. With format=npy (the default
        for .npy input) a .npy of shape (N, 3) or (F, N, 3) following the
        input, dtype=f32|f64 (default f64). Several frames need format=npy
        (422). N x F above --max-deform (default 20,000,000) is 413. A body
        that is neither a .npy nor a mesh is 415; one that does not parse or
        has the wrong vertex count is 422.
        The binding's weights and rest cage stay in an in-memory LRU
        (--weights-cache BYTES, default 1G) after the first deform; the
        X-Weights-Cache header says hit or miss.
        ?mesh=ID: the deformed mesh keeps the faces and
        attributes of that uploaded mesh (default: the mesh the binding was
        made from); a mesh whose vertex count differs is 422. A body sent
        with Content-Encoding: zstd or gzip is decoded first (the decoded
        size counting against --max-body); any other encoding is 415.
      parameters:
        - {name: format, in: query, schema: {type: string, enum: [obj, "off", ply, gltf, glb, npy]}}
        - {$ref: "#/components/parameters/dtype"}
        - {name: mesh, in: query, description: the uploaded mesh whose faces and attributes the answer keeps, schema: {$ref: "#/components/schemas/ContentId"}}
      requestBody:
        required: true
        content:
          application/x-npy: {schema: {type: string, format: binary, minLength: 1}}
          model/obj: {schema: {type: string, format: binary, minLength: 1}}
          model/x-off: {schema: {type: string, format: binary, minLength: 1}}
          application/ply: {schema: {type: string, format: binary, minLength: 1}}
          model/stl: {schema: {type: string, format: binary, minLength: 1}}
          model/gltf-binary: {schema: {type: string, format: binary, minLength: 1}}
          model/gltf+json: {schema: {type: string, format: binary, minLength: 1}}
          application/octet-stream: {schema: {type: string, format: binary, minLength: 1}}
      responses:
        "200":
          description: Deformed mesh or .npy
          headers:
            X-Weights-Cache: {required: true, schema: {type: string, enum: [hit, miss]}}
          content:
            application/x-npy: {schema: {type: string, format: binary}}
            model/obj: {schema: {type: string}}
            model/x-off: {schema: {type: string}}
            application/ply: {schema: {type: string, format: binary}}
            model/gltf-binary: {schema: {type: string, format: binary}}
            model/gltf+json: {schema: {type: string}}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
        "413": {$ref: "#/components/responses/Problem"}
        "415": {$ref: "#/components/responses/Problem"}
        "422": {$ref: "#/components/responses/Problem"}
  /v1/jobs:
    get:
      operationId: listJobs
      summary: Jobs in creation order, paginated.
      parameters:
        - {$ref: "#/components/parameters/limit"}
        - {name: after, in: query, description: a job id (from a page's next); list the jobs created after it; an id of no job is 400, schema: {$ref: "#/components/schemas/JobId"}}
      responses:
        "200":
          description: "{jobs: [Job], next: URL or null}; also a Link rel=next header."
          content:
            application/json:
              schema:
                type: object
                required: [jobs, next]
                properties:
                  jobs: {type: array, items: {$ref: "#/components/schemas/Job"}}
                  next: {type: [string, "null"]}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /v1/jobs/{id}:
    parameters:
      - {$ref: "#/components/parameters/jobId"}
    get:
      operationId: getJob
      summary: Job state and progress.
      responses:
        "200":
          description: Job (Retry-After 1 while queued or running)
          content: {application/json: {schema: {$ref: "#/components/schemas/Job"}}}
          links:
            GetBinding: {operationId: getBinding, parameters: {id: "$response.body#/binding"}}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
    delete:
      operationId: deleteJob
      summary: Remove a finished job's record.
      description: |
        A succeeded, failed or canceled job's record is deleted (204);
        afterwards GET and DELETE of the id are 404. The binding a succeeded
        job made stays. A queued or running job is 409 (job-active): cancel
        it first with POST /v1/jobs/{id}:cancel.
      responses:
        "204": {description: Deleted}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
        "409": {$ref: "#/components/responses/Problem"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}
  /v1/jobs/{id}:cancel:
    parameters:
      - {$ref: "#/components/parameters/jobId"}
    post:
      operationId: cancelJob
      summary: Cancel a job (long-running-operation style).
      description: |
        A queued job is canceled at once (200, state canceled). A running job
        is asked to stop (202, cancel_requested true, Retry-After 1); it ends
        canceled within one progress step and leaves no binding. A finished
        job is 409 (job-finished).
      responses:
        "200":
          description: Canceled
          content: {application/json: {schema: {$ref: "#/components/schemas/Job"}}}
        "202":
          description: Cancel requested
          content: {application/json: {schema: {$ref: "#/components/schemas/Job"}}}
        "400": {$ref: "#/components/responses/Problem"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/Problem"}
        "409": {$ref: "#/components/responses/Problem"}
  /v1/warps:
    post:
      operationId: createWarp
      summary: Warp an image by a 2D cage and its deformed copy (synchronous).
      description: |
        One-shot image deformation (the thesis's §3.4; `cagebind warp`).
        The image is a PNG (8 or 16 bit) or a JPEG (8 bit) in base64; the
        cages are polygons in the image's pixels (origin at the top-left
        corner, y down, pixel centres at +0.5). The rest cage must be simple
        (422 cage-refused, with the reason); one that turns the other way is
        reversed, the deformed cage with it; a deformed cage with another
        vertex count is 422. Coordinates (mvc, green or harmonic) are
        computed at the nodes of a grid of `grid`-pixel cells (default 4) and
        each moved cell is drawn from its rest cell. The answer is a PNG of
        the input's size and depth, transparent outside the cage unless
        keep_outside, with the input's colour profile. An image above 64 Mi
        pixels is 413 from its header. X-Warp-Cells, X-Warp-Angle-Deviation
        (mean deviation of the warped cells' corners from 90 degrees) and
        X-Warp-Area-Ratio (mean area ratio) describe the warped grid.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [image, cage, deformed]
              properties:
                image: {type: string, format: byte, pattern: "^[A-Za-z0-9+/]*={0,2}$", description: the PNG or JPEG file in base64 (RFC 4648)}
                cage: {$ref: "#/components/schemas/Polygon2D"}
                deformed: {$ref: "#/components/schemas/Polygon2D"}
                method: {type: string, enum: [mvc, green, harmonic], default: mvc}
                grid: {type: number, minimum: 1, maximum: 4096, default: 4}
                keep_outside: {type: boolean, default: false}
                backward: {type: boolean, default: false}
      responses:
        "200":
          description: The warped image
          headers:
            X-Warp-Cells: {required: true, schema: {type: integer}}
            X-Warp-Angle-Deviation: {schema: {type: number}}
            X-Warp-Area-Ratio: {schema: {type: number}}
          content:
            image/png: {schema: {type: string, format: binary}}
        "400": {$ref: "#/components/responses/Problem"}
        "413": {$ref: "#/components/responses/Problem"}
        "415": {$ref: "#/components/responses/Problem"}
        "422": {$ref: "#/components/responses/Problem"}
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: a token printed by `cagebindd token add` (cb_ and 43 base64url characters)
  parameters:
    id:
      name: id
      in: path
      required: true
      schema: {$ref: "#/components/schemas/ContentId"}
    jobId:
      name: id
      in: path
      required: true
      schema: {$ref: "#/components/schemas/JobId"}
    format:
      name: format
      in: query
      description: the upload's format; wins over Content-Type and sniffing (another name is 422 unknown-format)
      schema: {type: string, enum: [obj, "off", ply, stl, gltf, glb]}
    download:
      name: download
      in: query
      description: 1 or true answers the stored file instead of the summary; another value than 0, 1, false, true is 400
      schema: {type: string, enum: ["0", "1", "false", "true"]}
    limit:
      name: limit
      in: query
      schema: {type: integer, minimum: 1, maximum: 1000, default: 50}
    uiBinding: {name: binding, in: query, description: "the page opens this binding (read by the page)", schema: {type: string}}
    uiCompare: {name: compare, in: query, description: "ID1,ID2: two bindings of one mesh side by side (read by the page)", schema: {type: string}}
    uiJob: {name: job, in: query, description: "a job whose progress the page follows (read by the page)", schema: {type: string}}
    uiTest: {name: test, in: query, description: "1: the page exposes window.__cagebind for browser tests", schema: {type: string}}
    dtype:
      name: dtype
      in: query
      schema: {type: string, enum: [f32, f64], default: f64}
    part:
      name: part
      in: query
      description: phi, the C cage-vertex columns; psi, the F Green face columns; absent, all columns
      schema: {type: string, enum: [phi, psi]}
    range:
      name: Range
      in: header
      description: bytes=FIRST-LAST, bytes=FIRST- or bytes=-SUFFIX on the identity encoding; any other value is ignored
      schema: {type: string}
  requestBodies:
    MeshFile:
      required: true
      description: The file; an empty body is 400 empty-body.
      content:
        model/obj: {schema: {$ref: "#/components/schemas/MeshBytes"}}
        model/x-off: {schema: {$ref: "#/components/schemas/MeshBytes"}}
        application/ply: {schema: {$ref: "#/components/schemas/MeshBytes"}}
        model/stl: {schema: {$ref: "#/components/schemas/MeshBytes"}}
        model/gltf-binary: {schema: {$ref: "#/components/schemas/MeshBytes"}}
        model/gltf+json: {schema: {$ref: "#/components/schemas/MeshBytes"}}
        application/octet-stream: {schema: {$ref: "#/components/schemas/MeshBytes"}}
  responses:
    Problem:
      description: RFC 9457 problem
      content:
        application/problem+json: {schema: {$ref: "#/components/schemas/Problem"}}
    InsufficientStorage:
      description: |
        The data directory's disk is full (insufficient-storage). DELETE
        of meshes, cages or bindings frees space (the disk reserve,
        --reserve, is released for it); writes work again without a restart.
    Unauthorized:
      description: No token, or one that is not valid (only with --tokens)
      headers:
        WWW-Authenticate: {required: true, schema: {type: string}, description: 'Bearer realm="cagebind", with error="invalid_token" for a wrong one'}
      content:
        application/problem+json: {schema: {$ref: "#/components/schemas/Problem"}}
    MeshCreated:
      description: Mesh summary (201 stored now, 200 the same bytes were stored before)
      headers:
        Location: {required: true, schema: {type: string}, description: "/v1/meshes/{id}"}
        ETag: {required: true, schema: {type: string}}
      content:
        application/json: {schema: {$ref: "#/components/schemas/Object"}}
      links:
        GetMesh: {operationId: getMesh, parameters: {id: "$response.body#/id"}}
        HeadMesh: {operationId: headMesh, parameters: {id: "$response.body#/id"}}
        DeleteMesh: {operationId: deleteMesh, parameters: {id: "$response.body#/id"}}
        GetMeshGeometry: {operationId: getMeshGeometry, parameters: {id: "$response.body#/id"}}
        BindMesh: {operationId: createBinding, requestBody: {mesh: "$response.body#/id"}}
    CageCreated:
      description: Cage summary with its validation report (201 stored now, 200 stored before)
      headers:
        Location: {required: true, schema: {type: string}, description: "/v1/cages/{id}"}
        ETag: {required: true, schema: {type: string}}
      content:
        application/json: {schema: {$ref: "#/components/schemas/Object"}}
      links:
        GetCage: {operationId: getCage, parameters: {id: "$response.body#/id"}}
        HeadCage: {operationId: headCage, parameters: {id: "$response.body#/id"}}
        DeleteCage: {operationId: deleteCage, parameters: {id: "$response.body#/id"}}
        GetCageGeometry: {operationId: getCageGeometry, parameters: {id: "$response.body#/id"}}
        BindCage: {operationId: createBinding, requestBody: {cage: "$response.body#/id"}}
    ObjectOrFile:
      description: The summary, or with download=1 the stored file
      headers:
        ETag: {required: true, schema: {type: string}}
      content:
        application/json: {schema: {$ref: "#/components/schemas/Object"}}
        model/obj: {schema: {type: string}}
        model/x-off: {schema: {type: string}}
        application/ply: {schema: {type: string, format: binary}}
        model/stl: {schema: {type: string, format: binary}}
        model/gltf-binary: {schema: {type: string, format: binary}}
        model/gltf+json: {schema: {type: string}}
  schemas:
    Usage:
      type: object
      required: [tenant, role, bytes, objects, jobs_queued, jobs_running, quota_bytes, quota_jobs]
      properties:
        tenant: {type: string}
        role: {enum: [admin, user]}
        bytes: {type: integer, minimum: 0}
        objects: {type: integer, minimum: 0, description: meshes, cages and bindings it owns}
        jobs_queued: {type: integer, minimum: 0}
        jobs_running: {type: integer, minimum: 0}
        quota_bytes: {type: integer, minimum: 0, description: 0 is no limit}
        quota_jobs: {type: integer, minimum: 0, description: 0 is no limit}
    Polygon2D:
      type: array
      description: the vertices [x, y] of a closed polygon, in order (at most 16384)
      maxItems: 16384
      items: {type: array, minItems: 2, maxItems: 2, items: {type: number}}
    ContentId:
      type: string
      pattern: "^sha256:[0-9a-f]{64}$"
    JobId:
      type: string
      pattern: "^job-[0-9a-f]{24}$"
    MeshBytes:
      type: string
      format: binary
      minLength: 1
    Method:
      type: string
      enum: [mvc, green, harmonic, imvc, qmvc]
    Precision:
      type: string
      enum: [fp32, fp64]
      default: fp32
    Problem:
      type: object
      required: [type, title, status, detail, instance]
      properties:
        type: {type: string, pattern: "^urn:cagebind:problem:[a-z0-9-]+$"}
        title: {type: string}
        status: {type: integer, minimum: 400, maximum: 599}
        detail: {type: string}
        instance: {type: string}
        request_id: {type: string}
        reasons: {type: array, items: {type: string}}
        report: {type: [object, "null"]}
    Object:
      type: object
      required: [id, kind, format, content_type, bytes, vertices, triangles, bbox, created]
      properties:
        id: {$ref: "#/components/schemas/ContentId"}
        kind: {type: string, enum: [mesh, cage]}
        format: {type: string, enum: [obj, "off", ply, stl, gltf, glb]}
        content_type: {type: string}
        bytes: {type: integer, minimum: 1}
        vertices: {type: integer, minimum: 1}
        triangles: {type: integer, minimum: 1}
        bbox:
          type: object
          required: [min, max]
          properties:
            min: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
            max: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
        created: {type: string, format: date-time}
        geometry: {$ref: "#/components/schemas/ContentId", description: "sha256 of the parsed geometry (positions bit for bit; a cage's polygons too), the input of binding ids (docs/formats.md); uploads stored by older releases get it when a bind first names them"}
        report: {type: [object, "null"], description: cage validation report (cages only)}
    BindRequest:
      description: |
        A bind request; method selects the schema of params (each method's
        parameters, ranges, defaults and choices come from the method
        registry, lib/methods; tests/test_methods.c checks this document
        against it).
      oneOf:
        - $ref: "#/components/schemas/BindMvc"
        - $ref: "#/components/schemas/BindGreen"
        - $ref: "#/components/schemas/BindHarmonic"
        - $ref: "#/components/schemas/BindImvc"
        - $ref: "#/components/schemas/BindQmvc"
      discriminator:
        propertyName: method
        mapping:
          mvc: "#/components/schemas/BindMvc"
          green: "#/components/schemas/BindGreen"
          harmonic: "#/components/schemas/BindHarmonic"
          imvc: "#/components/schemas/BindImvc"
          qmvc: "#/components/schemas/BindQmvc"
    BindMvc:
      type: object
      required: [mesh, cage, method]
      additionalProperties: false
      properties:
        mesh: {$ref: "#/components/schemas/ContentId"}
        cage: {$ref: "#/components/schemas/ContentId"}
        method: {const: mvc}
        precision: {$ref: "#/components/schemas/Precision"}
        params: {$ref: "#/components/schemas/MvcParams"}
    BindGreen:
      type: object
      required: [mesh, cage, method]
      additionalProperties: false
      properties:
        mesh: {$ref: "#/components/schemas/ContentId"}
        cage: {$ref: "#/components/schemas/ContentId"}
        method: {const: green}
        precision: {$ref: "#/components/schemas/Precision"}
        params: {$ref: "#/components/schemas/GreenParams"}
    BindHarmonic:
      type: object
      required: [mesh, cage, method]
      additionalProperties: false
      properties:
        mesh: {$ref: "#/components/schemas/ContentId"}
        cage: {$ref: "#/components/schemas/ContentId"}
        method: {const: harmonic}
        precision: {$ref: "#/components/schemas/Precision"}
        params: {$ref: "#/components/schemas/HarmonicParams"}
    BindImvc:
      type: object
      required: [mesh, cage, method]
      additionalProperties: false
      properties:
        mesh: {$ref: "#/components/schemas/ContentId"}
        cage: {$ref: "#/components/schemas/ContentId"}
        method: {const: imvc}
        precision: {$ref: "#/components/schemas/Precision"}
        params: {$ref: "#/components/schemas/ImvcParams"}
    BindQmvc:
      type: object
      required: [mesh, cage, method]
      additionalProperties: false
      properties:
        mesh: {$ref: "#/components/schemas/ContentId"}
        cage: {$ref: "#/components/schemas/ContentId"}
        method: {const: qmvc}
        precision: {$ref: "#/components/schemas/Precision"}
        params: {$ref: "#/components/schemas/QmvcParams"}
    MvcParams:
      type: object
      additionalProperties: false
      properties:
        tol_rel: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 1.0e-10, description: geometric tolerance relative to the cage's diagonal; in the binding id only when given}
    GreenParams:
      type: object
      additionalProperties: false
      properties:
        tol_rel: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 1.0e-10, description: geometric tolerance relative to the cage's diagonal; in the binding id only when given}
    QmvcParams:
      type: object
      additionalProperties: false
      properties:
        tol_rel: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 1.0e-10, description: geometric tolerance relative to the cage's diagonal; in the binding id only when given}
    HarmonicParams:
      type: object
      additionalProperties: false
      properties:
        resolution: {type: integer, minimum: 16, maximum: 256, default: 64, description: grid cells along the cage's longest side}
        tolerance: {type: number, minimum: 1.0e-12, maximum: 0.1, default: 1.0e-6, description: relative residual at which the solve stops}
        solver: {type: string, enum: [multigrid, cg, jacobi], default: multigrid}
        boundary: {type: string, enum: [hat, linear, subcell], default: subcell}
        correction: {type: string, enum: [none, exact], default: exact}
    ImvcParams:
      type: object
      additionalProperties: false
      properties:
        distance: {type: string, enum: [edges, surface], default: edges}
        correction: {type: string, enum: [exact, thesis, none], default: exact}
        surface_subdiv: {type: integer, minimum: 1, maximum: 64, default: 4, description: "distance surface: Steiner segments per cage edge; in the binding id only when given"}
    Geometry:
      type: object
      required: [id, kind, vertices, triangles, positions, indices]
      properties:
        id: {$ref: "#/components/schemas/ContentId"}
        kind: {type: string, enum: [mesh, cage]}
        vertices: {type: integer, minimum: 1}
        triangles: {type: integer, minimum: 1}
        positions: {type: array, items: {type: number}, description: "x, y, z of each vertex, 3 x vertices reals"}
        indices: {type: array, items: {type: integer, minimum: 0}, description: "three vertex indices (from 0) per triangle"}
    Job:
      type: object
      required: [id, href, state, mesh, cage, method, precision, params, progress, created, started, finished, device, error, cancel_requested, binding]
      properties:
        id: {$ref: "#/components/schemas/JobId"}
        href: {type: string}
        state: {type: string, enum: [queued, running, succeeded, failed, canceled]}
        mesh: {type: string}
        cage: {type: string}
        method: {$ref: "#/components/schemas/Method"}
        precision: {type: string}
        params: {type: object}
        progress:
          type: object
          required: [fraction, stage, done, total]
          properties:
            fraction: {type: number, minimum: 0, maximum: 1}
            stage: {type: string}
            done: {type: integer}
            total: {type: integer}
        created: {type: string, format: date-time}
        started: {type: [string, "null"], format: date-time}
        finished: {type: [string, "null"], format: date-time}
        device: {type: [string, "null"]}
        error:
          description: |
            Why a failed job failed, a problem whose type is one of
            mesh-unreadable, cage-unreadable (422), bind-failed (422, 500,
            507), store-failed (500), insufficient-storage (507: the disk
            filled while the weights were written) or interrupted (500: the
            job was running through two unclean exits of the daemon, a crash
            or SIGKILL, and is not run again; post the binding again).
          oneOf: [{$ref: "#/components/schemas/Problem"}, {type: "null"}]
        cancel_requested: {type: boolean}
        binding: {type: [string, "null"]}
    Binding:
      type: object
      required: [id, mesh, cage, method, precision, params, points, columns, phi, psi, weights, created, job]
      properties:
        id: {$ref: "#/components/schemas/ContentId"}
        mesh: {$ref: "#/components/schemas/ContentId"}
        cage: {$ref: "#/components/schemas/ContentId"}
        method: {$ref: "#/components/schemas/Method"}
        precision: {type: string}
        params: {type: [object, "null"]}
        engine: {type: string, description: "where it ran, <device>-<precision>: opencl-fp32, opencl-fp64 or cpu-fp64 (bindings stored by older releases keep their release string here)"}
        version: {type: string, description: the cagebind release that computed the weights}
        weights_version: {type: integer, description: what the weights are; part of the binding id}
        triangulation: {type: string, description: "the rule that split the cage's polygons into the triangles the weights use (quad-shorter-diagonal,fan-convex,ear-clip; README, Formats)"}
        device: {type: string}
        points: {type: integer}
        columns: {type: integer}
        phi: {type: integer}
        psi: {type: integer}
        weights_blob: {type: string}
        weights:
          type: object
          properties:
            stored_dtype: {type: string, enum: [f32, f64], description: "the blob's values: f32 for fp32 bindings, f64 for fp64 ones and for bindings stored before f32 blobs"}
            href: {type: string}
            bytes: {type: integer}
        quality: {type: [object, "null"], description: cb_quality_json}
        report:
          type: object
          description: |
            harmonic and imvc only: the method's report (cb_harmonic_report:
            grid [nx, ny, nz], cell, cells_interior/boundary/exterior,
            memory_bytes, levels, iterations, fine_sweeps, residual,
            max_change, thesis_stop_iteration, thesis_stop_residual,
            outside_points, drift_max, recon_err_max_rel, on_device, threads,
            seconds {classify, boundary, solve, sample}; cb_imvc_report:
            negative_eigenvalues, negative_eig_mass, clamped, raised,
            surface_points, err_before_mean/max(_rel), err_after_mean/max,
            pou_after_max, seconds {distances, mvc, product, correction}).
            Numbers that do not apply are null.
        created: {type: string, format: date-time}
        job: {$ref: "#/components/schemas/JobId"}
    Sidecar:
      description: docs/formats.md describes every field; the ones a client of the API relies on are listed.
      type: object
      required: [binding, method, params, precision, engine, cage]
      properties:
        binding: {$ref: "#/components/schemas/ContentId"}
        method: {$ref: "#/components/schemas/Method"}
        params: {type: object}
        precision: {$ref: "#/components/schemas/Precision"}
        engine: {type: string, description: "<device>-<precision>, e.g. opencl-fp32"}
        version: {type: string}
        quality: {type: [object, "null"]}
        sparse:
          type: object
          properties:
            threshold: {type: number}
            nnz: {type: integer}
        cage:
          type: object
          required: [vertices, triangles]
          properties:
            vertices: {type: array, items: {type: array, items: {type: number}, minItems: 3, maxItems: 3}}
            triangles: {type: array, items: {type: array, items: {type: integer, minimum: 0}, minItems: 3, maxItems: 3}}
            stretch: {type: array, items: {type: number}, description: "Green only: the per-triangle stretch factor"}
