"""The HTTP API (FastAPI; OpenAPI docs at /docs) over the commands' contracts, a job store, and the design page at /.

Errors are ``{"error": {"type", "message"}}``: 400 for bad input (the CLI's one-line message), 404 for an unknown
rover, soil, job or file, 413 for a body over its limit, 422 for a body that does not fit the schema, 401 without
the token when one is set, and 500 only for rover-pin's own bugs (logged with a traceback, never sent).

The synchronous endpoints call the commands' functions (:mod:`rover_pin.commands`) with the request the body makes
and a rover from the service's cache, and answer the bytes ``rover-pin COMMAND --json`` prints. Jobs run the
command line in a worker process (:mod:`.jobs`).
"""

import hashlib
import logging
import threading
from contextlib import asynccontextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from starlette.concurrency import run_in_threadpool

from ..commands.messages import cli_message
from ..errors import RoverPinError
from ..commands.specs import COMMANDS
from .bridge import RoverCache, SchemaError, command_spec
from .jobs import JOB_COMMANDS, Dispatcher
from .store import Store

LOG = logging.getLogger("rover_pin.service")
MAX_URDF_BYTES = 2 * 1024 * 1024
MAX_SOIL_BYTES = 64 * 1024
MAX_HEIGHTMAP_BYTES = 256 * 1024 * 1024
HEIGHTMAP_TYPES = {"application/x-npz": ".npz", "application/octet-stream": ".npz", "text/csv": ".csv",
                   "image/tiff": ".tif"}
"""Content type of an uploaded DEM -> the suffix its reader goes by."""
PAGE = Path(__file__).with_name("page.html")
NO_ROVER = ("wheel", "report", "fit", "study juno")
"""Commands whose body needs no rover."""


def _analyze(request, load):
    from ..commands.analyze import analyze

    return analyze(request, load)


def _stability(request, load):
    from ..commands.stability import stability

    return stability(request, load)


def _wheel(request, load):
    from ..commands.wheel import wheel

    return wheel(request)


SYNCHRONOUS = {"analyze": _analyze, "wheel": _wheel, "stability": _stability}
"""The synchronous endpoints: command -> function(request, load) returning its JSON contract."""


class ApiError(Exception):
    def __init__(self, status: int, kind: str, message: str):
        super().__init__(message)
        self.status, self.kind, self.message = status, kind, message


def _error(status: int, kind: str, message: str):
    return JSONResponse({"error": {"type": kind, "message": message}}, status_code=status)


@dataclass
class Inputs:
    """Turns bodies into requests: rovers and soils resolved from the store or the library, never a server path."""

    store: Store
    rovers: RoverCache

    def rover_path(self, value) -> str:
        from ..shipped import SHIPPED_ROVERS, shipped_urdf

        if not isinstance(value, str):
            raise ApiError(422, "SchemaError", "rover: give a shipped rover's name or an uploaded rover's id")
        if value in SHIPPED_ROVERS:
            return str(shipped_urdf(value))
        record = self.store.rover(value)
        if record is None:
            raise ApiError(404, "NotFound", f"unknown rover {value!r}; GET /rovers lists them")
        return record["path"]

    def soil_value(self, value) -> str:
        from ..terramechanics import LIBRARY

        if value in LIBRARY:
            return value
        record = self.store.soil(value) if isinstance(value, str) else None
        if record is None:
            raise ApiError(404, "NotFound", f"unknown soil {value!r}; GET /soils lists them")
        return record["path"]

    def resolve(self, command: str, body: dict) -> tuple[dict, list[str], dict]:
        """(the body with its soils resolved, the positional arguments: the rover's path, {field: the server's file}
        for the fields the service resolves from its store: a map's heightmap)."""
        body = dict(body)
        positional, resolved = [], {}
        if "rover" in body:
            positional.append(self.rover_path(body.pop("rover")))
        elif command.split()[0] not in NO_ROVER and command not in NO_ROVER:
            raise ApiError(422, "SchemaError", "rover: required (a shipped rover's name or an uploaded rover's id)")
        takes_heightmap = command in COMMANDS and any(o.dest == "heightmap" for o in COMMANDS[command].options)
        if "heightmap" in body and takes_heightmap:  # an uploaded DEM's id: the server's file, never a path
            record = self.store.heightmap(body["heightmap"]) if isinstance(body["heightmap"], str) else None
            if record is None:
                raise ApiError(404, "NotFound", f"unknown heightmap {body['heightmap']!r}; POST /heightmaps uploads "
                               "one and GET /heightmaps lists them")
            body.pop("heightmap")
            resolved["heightmap"] = record["path"]
        if "soil" in body:
            body["soil"] = self.soil_value(body["soil"])
        if "soils" in body:  # study alpha's further soils: each from the library or the store, never a server path
            names = body["soils"].split(",") if isinstance(body["soils"], str) else body["soils"]
            if not isinstance(names, list):
                raise ApiError(422, "SchemaError", "soils: a list of soil names or ids")
            body["soils"] = ",".join(self.soil_value(name) for name in names)
        return body, positional, resolved

    def request(self, command: str, body: dict):
        """The typed request of ``command`` for a body (SchemaError when it does not fit)."""
        body, positional, resolved = self.resolve(command, body)
        spec = command_spec(command)
        given = {"urdf": positional[0]} if positional else {}
        return spec.request_from_body(body, **given, **resolved)


async def json_body(request: Request) -> dict:
    try:
        body = await request.json()
    except ValueError as e:
        raise ApiError(422, "SchemaError", f"the body is not JSON ({e})") from e
    if not isinstance(body, dict):
        raise ApiError(422, "SchemaError", "the body must be a JSON object")
    return body


def create_app(data_dir, token=None, workers=None, start_jobs: bool = True):
    """The FastAPI application over the store in ``data_dir`` (created if missing)."""
    store = Store(data_dir)
    recovered = store.recover()
    dispatcher = Dispatcher(store, workers)

    @asynccontextmanager
    async def lifespan(app):
        if recovered:  # said once the server is up: the first line printed stays the address
            LOG.warning("%d job(s) were running when the server stopped: marked failed (interrupted)", recovered)
        if start_jobs:
            dispatcher.start()
        yield
        if start_jobs:
            dispatcher.stop()

    app = FastAPI(title="rover-pin", description="Observative and predictive analysis of wheeled rovers on soft soil: "
                  "the CLI's JSON contracts over HTTP.", lifespan=lifespan)
    inputs = Inputs(store, RoverCache())
    app.state.store, app.state.dispatcher, app.state.inputs = store, dispatcher, inputs
    _add_error_handlers(app, token)
    _add_library_routes(app, store)
    _add_heightmap_routes(app, store)
    _add_command_routes(app, inputs)
    _add_job_routes(app, inputs, dispatcher)
    return app


def _add_error_handlers(app: FastAPI, token) -> None:
    @app.middleware("http")
    async def authorise(request: Request, call_next):
        if token and request.headers.get("authorization") != f"Bearer {token}":
            return _error(401, "Unauthorized", "this server needs the header 'Authorization: Bearer TOKEN'")
        return await call_next(request)

    @app.exception_handler(ApiError)
    async def api_error(request, exc: ApiError):
        return _error(exc.status, exc.kind, exc.message)

    @app.exception_handler(SchemaError)
    async def schema_error(request, exc: SchemaError):
        return _error(422, "SchemaError", str(exc))

    @app.exception_handler(RequestValidationError)
    async def validation_error(request, exc):
        first = exc.errors()[0] if exc.errors() else {}
        return _error(422, "SchemaError", f"{'.'.join(str(p) for p in first.get('loc', []))}: {first.get('msg', '')}")

    @app.exception_handler(RoverPinError)
    async def input_error(request, exc: RoverPinError):
        return _error(400, type(exc).__name__, cli_message(exc))

    @app.exception_handler(Exception)
    async def bug(request, exc: Exception):
        LOG.exception("rover-pin bug while serving %s %s", request.method, request.url.path)
        return _error(500, "InternalError", "rover-pin failed on this request; the server log has the details")


def _add_library_routes(app: FastAPI, store: Store) -> None:
    """The design page, the rovers and the soils."""

    @app.get("/", response_class=HTMLResponse)
    def page():
        return PAGE.read_text(encoding="utf-8")

    @app.get("/rovers")
    def rovers():
        return list(_shipped().values()) + [{**r, "shipped": False} for r in _public(store.rovers())]

    @app.post("/rovers")
    async def add_rover(request: Request):
        from ..model import rover_from_urdf_bytes

        if "xml" not in request.headers.get("content-type", ""):
            raise ApiError(422, "SchemaError", "send the URDF as the raw body with Content-Type: application/xml")
        data = await request.body()
        if len(data) > MAX_URDF_BYTES:
            raise ApiError(413, "TooLarge", f"the URDF is {len(data)} bytes; the limit is {MAX_URDF_BYTES}")
        rover = await run_in_threadpool(rover_from_urdf_bytes, data, "uploaded URDF")  # validated as the CLI does
        record = store.add_rover(rover.name, hashlib.sha256(data).hexdigest(), [w.joint for w in rover.wheels],
                                 data.decode("utf-8"))
        return _public([record])[0]

    @app.get("/rovers/{rover_id}")
    def get_rover(rover_id: str):
        if rover_id in _shipped():
            return _shipped()[rover_id]
        record = store.rover(rover_id)
        if record is None:
            raise ApiError(404, "NotFound", f"unknown rover {rover_id!r}; GET /rovers lists them")
        return {**_public([record])[0], "shipped": False}

    @app.get("/soils")
    def soils():
        from ..terramechanics import LIBRARY

        return ([{"id": name, **soil.to_dict(), "library": True} for name, soil in LIBRARY.items()]
                + [{"id": s["id"], "name": s["name"], "library": False} for s in store.soils()])

    @app.post("/soils")
    async def add_soil(request: Request):
        data = await request.body()
        if len(data) > MAX_SOIL_BYTES:
            raise ApiError(413, "TooLarge", f"the soil is {len(data)} bytes; the limit is {MAX_SOIL_BYTES}")
        soil = _parse_soil(data, request.headers.get("content-type", ""))
        from ..terramechanics.soil import soil_to_toml

        record = store.add_soil(soil.name, soil_to_toml(soil))
        return {"id": record["id"], "name": record["name"], "soil": soil.to_dict()}


def _add_heightmap_routes(app: FastAPI, store: Store) -> None:
    """Uploaded elevation models, validated as ``map`` reads them and kept once per SHA-256."""

    @app.post("/heightmaps")
    async def add_heightmap(request: Request):
        import tempfile

        from ..maps import read_dem

        kind = request.headers.get("content-type", "").split(";")[0].strip()
        if kind not in HEIGHTMAP_TYPES:
            raise ApiError(422, "SchemaError", "send the DEM as the raw body with Content-Type application/x-npz "
                           "(.npz), text/csv (x_m,y_m,z_m) or image/tiff (GeoTIFF)")
        data = await request.body()
        if len(data) > MAX_HEIGHTMAP_BYTES:
            raise ApiError(413, "TooLarge", f"the DEM is {len(data)} bytes; the limit is {MAX_HEIGHTMAP_BYTES}")
        suffix = HEIGHTMAP_TYPES[kind]
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / f"upload{suffix}"
            path.write_bytes(data)
            dem = await run_in_threadpool(read_dem, path)  # refused here as the command line refuses it
        hm = dem.heightmap
        record = store.add_heightmap(request.headers.get("x-name", f"upload{suffix}"), dem.sha256, suffix, data)
        (x0, x1), (y0, y1) = hm.bounds_m()
        return {"id": record["id"], "name": record["name"], "sha256": record["sha256"], "nx": int(hm.x_m.size),
                "ny": int(hm.y_m.size), "x_m": [x0, x1], "y_m": [y0, y1], "holes": int(hm.holes.sum())}

    @app.get("/heightmaps")
    def heightmaps():
        return [{"id": r["id"], "name": r["name"], "sha256": r["sha256"]} for r in store.heightmaps()]


def _parse_soil(data: bytes, content_type: str):
    import json

    from ..terramechanics.soil import toml_loads, soil_from_mapping

    try:
        text = data.decode("utf-8")
        mapping = json.loads(text) if "json" in content_type else toml_loads(text)
    except ValueError as e:
        raise ApiError(400, "SoilError", f"the soil is neither valid JSON nor TOML ({e})") from e
    table = mapping.get("soil", mapping) if isinstance(mapping, dict) else None
    if not isinstance(table, dict):
        raise ApiError(400, "SoilError", "expected a [soil] table or an object of soil fields")
    return soil_from_mapping(table, name=table.get("name", "uploaded"), source="uploaded soil")


def _with_heightmap(command: str, schema: dict) -> dict:
    """A body schema with the ``heightmap`` field (an uploaded DEM's id) where the command takes a heightmap."""
    if not any(o.dest == "heightmap" for o in COMMANDS[command].options):
        return schema
    return {**schema, "properties": {**schema.get("properties", {}), "heightmap": {
        "type": "string", "description": "an uploaded DEM's id (POST /heightmaps uploads one, GET /heightmaps lists "
        "them); with 3d: true"}}}


def _add_command_routes(app: FastAPI, inputs: Inputs) -> None:
    """The synchronous commands: analyze, wheel and stability (their --json contracts), and the scenes of view."""
    from ..io import dumps

    def mirror(command: str):
        async def handler(request: Request):
            typed = inputs.request(command, await json_body(request))
            payload = await run_in_threadpool(SYNCHRONOUS[command], typed, inputs.rovers.load)  # requests side by side
            return Response(dumps(payload) + "\n", media_type="application/json")

        handler.__name__ = f"post_{command}"
        schema = _with_heightmap(command, command_spec(command).body_schema(rover=command != "wheel"))
        app.post(f"/{command}", summary=f"the '{command} --json' contract, synchronously", openapi_extra={
            "requestBody": {"required": True, "content": {"application/json": {"schema": schema}}}})(handler)

    for command in SYNCHRONOUS:
        if command != "stability":
            mirror(command)

    stability_schema = command_spec("stability").body_schema()
    stability_schema = {**stability_schema, "properties": {**stability_schema.get("properties", {}), "figure": {
        "type": "string", "enum": list(FIGURE_TYPES), "description": "draw the envelope's figure in this format: "
        "the answer's figure_url downloads it (GET /figures/NAME); without it, no figure"}}}

    @app.post("/stability", summary="the 'stability --json' contract, synchronously; with figure, its figure to "
              "download", openapi_extra={"requestBody": {"required": True, "content": {"application/json": {
                  "schema": stability_schema}}}})
    async def post_stability(request: Request):
        body = await json_body(request)
        kind = body.pop("figure", None)
        if kind is not None and kind not in FIGURE_TYPES:
            raise ApiError(422, "SchemaError", f"figure: one of {', '.join(FIGURE_TYPES)}")
        typed = inputs.request("stability", body)
        payload = await run_in_threadpool(SYNCHRONOUS["stability"], typed, inputs.rovers.load)
        if kind is not None:
            name = await run_in_threadpool(_stability_figure, inputs.store, payload, kind)
            payload = {**payload, "figure": name, "figure_url": f"/figures/{name}"}
        return Response(dumps(payload) + "\n", media_type="application/json")

    @app.get("/figures/{name}")
    def figure(name: str):
        path = inputs.store.folder / "figures" / name
        if "/" in name or name.startswith(".") or not path.is_file():
            raise ApiError(404, "NotFound", f"no figure {name!r}; POST /stability with figure draws one")
        return FileResponse(path, media_type=FIGURE_TYPES[path.suffix.lstrip(".")])

    view_schema = {"requestBody": {"required": True, "content": {"application/json": {
        "schema": command_spec("view").body_schema()}}}}

    @app.post("/view", response_class=HTMLResponse, summary="the Meshcat scene of 'view --html' (a page)",
              openapi_extra=view_schema)
    async def view(request: Request):
        from ..commands.view import html_page

        typed = inputs.request("view", await json_body(request))
        return HTMLResponse(await run_in_threadpool(html_page, typed, inputs.rovers.load))  # a second or two

    @app.post("/scene", summary="the scene of 'view' as Meshcat commands (view --commands), for a page showing it",
              openapi_extra=view_schema)
    async def scene(request: Request):
        import json

        from ..commands.view import scene_commands

        typed = inputs.request("view", await json_body(request))
        payload = await run_in_threadpool(scene_commands, typed, inputs.rovers.load)
        return Response(json.dumps(payload), media_type="application/json")


_FIGURE_LOCK = threading.Lock()
FIGURE_TYPES = {"png": "image/png", "svg": "image/svg+xml", "pdf": "application/pdf"}
"""The figure formats the service draws -> their media types."""


def _stability_figure(store: Store, payload: dict, kind: str) -> str:
    """Draw a stability envelope's figure into the store's figures folder, once per answer; returns its file name
    (named by the SHA-256 of the answer, so that the same request downloads the same file)."""
    from ..io import dumps
    from ..stability import envelope_figure

    name = f"stability-{hashlib.sha256(dumps(payload).encode()).hexdigest()[:16]}.{kind}"
    path = store.folder / "figures" / name
    with _FIGURE_LOCK:  # pyplot's state is shared by the threads that serve requests
        if not path.is_file():
            path.parent.mkdir(parents=True, exist_ok=True)
            envelope_figure(payload, [path])
    return name


def job_argv(inputs: Inputs, command: str, body: dict) -> list[str]:
    """The command line a job runs for a body, with the outputs the service chooses (checked before it queues)."""
    spec = command_spec(command)
    body, positional, resolved = inputs.resolve(command, body)
    chosen = {"simulate": {"out": "run.npz", "csv": True}, "report": {"out": "report"},
              "fit": {"out": "soil.toml", "plot": "fit.png"},
              "map": {"out": "map.npz", "plot": "map.png"}}.get(command, {"out": "study"})
    chosen.update(resolved)
    if command == "fit":
        positional = ["data.csv"]
    if command.startswith("study") and command != "study juno":  # one cache of finished points for all jobs
        chosen["cache"] = str(inputs.store.folder / "study-cache")
    if any(o.dest == "json" for o in spec.options):
        chosen["json"] = True
    return spec.argv_from_body(body, positional, chosen)


def _add_job_routes(app: FastAPI, inputs: Inputs, dispatcher: Dispatcher) -> None:
    store = inputs.store

    @app.post("/jobs")
    async def add_job(request: Request):
        body = await json_body(request)
        command = body.pop("command", None)
        if command not in JOB_COMMANDS:
            raise ApiError(422, "SchemaError", f"command: one of {', '.join(JOB_COMMANDS)}")
        if command == "study":
            kind = body.pop("kind", None)
            if not isinstance(kind, str):
                raise ApiError(422, "SchemaError", "kind: the study (alpha, radius, com, soil, juno, montecarlo, "
                               "traverse)")
            command = f"study {kind}"
        files = {}
        if command == "fit":  # the measurements travel in the body: {"data_csv": "radius_m,width_m,..."}
            data = body.pop("data_csv", None)
            if not isinstance(data, str):
                raise ApiError(422, "SchemaError", "data_csv: the measurement CSV's text (the header "
                               "radius_m,width_m,load_N,slip,drawbar_pull_N,sinkage_m,torque_Nm)")
            files["data.csv"] = data
        argv = job_argv(inputs, command, body)  # a body the CLI would refuse is refused now, not in the worker
        return {"id": store.add_job(command, {"argv": argv, "request": body}, files)}

    @app.get("/jobs/{job_id}")
    def get_job(job_id: str):
        job = store.job(job_id)
        if job is None:
            raise ApiError(404, "NotFound", f"unknown job {job_id!r}")
        folder = store.job_folder(job_id)
        files = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()
                       and not p.name.endswith(".part") and ".tmp" not in p.name and p.name not in ("progress",)
                       and "cache" not in p.relative_to(folder).parts
                       and not any(part.endswith(".tiles") for part in p.relative_to(folder).parts[:-1]))
        warnings = (job["result"] or {}).get("warnings", []) if isinstance(job["result"], dict) else []
        return {"id": job_id, "command": job["kind"], "status": job["status"], "progress": job["progress"],
                "worker_pid": job["pid"] if job["status"] == "running" else None,
                "worker_pgid": job.get("pgid") if job["status"] == "running" else None,
                "warnings": warnings, "result": job["result"] if job["status"] == "done" else None,
                "error": job["error"], "files": files, "file_urls": [f"/jobs/{job_id}/files/{f}" for f in files]}

    @app.delete("/jobs/{job_id}")
    def cancel_job(job_id: str):
        if store.job(job_id) is None:
            raise ApiError(404, "NotFound", f"unknown job {job_id!r}")
        return {"id": job_id, "cancelled": dispatcher.cancel(job_id), "status": store.job(job_id)["status"]}

    @app.post("/jobs/{job_id}/retry")
    def retry_job(job_id: str):
        job = store.job(job_id)
        if job is None:
            raise ApiError(404, "NotFound", f"unknown job {job_id!r}")
        if job["status"] not in ("failed", "cancelled"):
            raise ApiError(400, "InputError", f"job {job_id} is {job['status']}; only failed or cancelled jobs retry")
        store.update_job(job_id, status="queued", progress=0.0, error=None, result=None, started=None,
                         finished=None)
        return {"id": job_id, "status": "queued"}

    @app.get("/jobs/{job_id}/files/{name:path}")
    def job_file(job_id: str, name: str):
        folder = store.job_folder(job_id)
        parts = name.split("/")
        if (store.job(job_id) is None or any(p in ("", ".", "..") or p.startswith(".") for p in parts)
                or name.endswith(".part") or not (folder / name).is_file()):
            raise ApiError(404, "NotFound", f"job {job_id} has no file {name!r}")
        return FileResponse(folder / name)


@lru_cache(maxsize=1)
def _shipped() -> dict:
    """{name: record} of the shipped rovers (read once)."""
    from ..model import load_rover
    from ..shipped import SHIPPED_ROVERS, shipped_urdf

    out = {}
    for name in SHIPPED_ROVERS:
        path = shipped_urdf(name)
        rover = load_rover(path)
        out[name] = {"id": name, "name": name, "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
                     "wheels": [w.joint for w in rover.wheels], "axles": _axle_joints(rover),
                     "passive_joints": list(rover.passive_joints), "shipped": True}
    return out


def _axle_joints(rover) -> list[list[str]]:
    """The rover's axles, front to rear, as their wheels' joint names (what a split per axle is given for)."""
    from ..model import axles

    return [[rover.wheels[k].joint for k in group] for group in axles(rover)]


@lru_cache(maxsize=256)
def _uploaded_joints(path: str, sha256: str) -> tuple:
    """(axles, passive joints) of an uploaded rover (its URDF never changes under its SHA-256: read once)."""
    from ..model import load_rover

    rover = load_rover(path)
    return _axle_joints(rover), list(rover.passive_joints)


def _public(records: list[dict]) -> list[dict]:
    """Rover records without their server paths, with their axles (front to rear) and their passive joints (the
    rockers and bogies a differential may couple: the design page offers them)."""
    out = []
    for r in records:
        axles, passive = _uploaded_joints(r["path"], r["sha256"])
        out.append({"id": r["id"], "name": r["name"], "sha256": r["sha256"], "wheels": r["wheels"], "axles": axles,
                    "passive_joints": passive})
    return out
