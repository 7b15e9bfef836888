"""The HTTP API (FastAPI; OpenAPI docs at /docs) over the CLI's contracts, a job store, and the design page at /.

Errors are ``{"error": {"type", "message"}}``: 400 for bad input (the CLI's one-line message), 404 for an unknown
rover, soil, job or file, 413 for a body over its limit, 422 for a body that does not fit the schema, 401 without
the token when one is set, and 500 only for rover-pin's own bugs (logged with a traceback, never sent).
"""

import hashlib
import logging
from contextlib import asynccontextmanager
from functools import lru_cache
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse
from starlette.concurrency import run_in_threadpool

from ..errors import RoverPinError
from .bridge import (SchemaError, _parser, body_schema, body_to_argv, run_command, run_text_command,
                     subcommand_parser)
from .jobs import JOB_COMMANDS, Dispatcher
from .store import Store

LOG = logging.getLogger("rover_pin.service")
MAX_URDF_BYTES = 2 * 1024 * 1024
MAX_SOIL_BYTES = 64 * 1024
PAGE = Path(__file__).with_name("page.html")


class ApiError(Exception):
    def __init__(self, status: int, kind: str, message: str):
        super().__init__(message)
        self.status, self.kind, self.message = status, kind, message


def create_app(data_dir, token=None, workers=None, start_jobs: bool = True):
    """The FastAPI application over the store in ``data_dir`` (created if missing)."""
    store = Store(data_dir)
    recovered = store.recover()
    if recovered:
        LOG.warning("%d job(s) were running when the server stopped: marked failed (interrupted)", recovered)
    dispatcher = Dispatcher(store, workers)

    @asynccontextmanager
    async def lifespan(app):
        if start_jobs:
            dispatcher.start()
        yield
        if start_jobs:
            dispatcher.stop()

    app = FastAPI(title="rover-pin", description="Observative and predictive analysis of wheeled rovers on soft soil: "
                  "the CLI's JSON contracts over HTTP.", lifespan=lifespan)
    app.state.store, app.state.dispatcher = store, dispatcher

    def error(status: int, kind: str, message: str):
        return JSONResponse({"error": {"type": kind, "message": message}}, status_code=status)

    @app.middleware("http")
    async def authorise(request: Request, call_next):
        if token and request.headers.get("authorization") != f"Bearer {token}":
            return error(401, "Unauthorized", "this server needs the header 'Authorization: Bearer TOKEN'")
        return await call_next(request)

    @app.exception_handler(ApiError)
    async def api_error(request, exc: ApiError):
        return error(exc.status, exc.kind, exc.message)

    @app.exception_handler(SchemaError)
    async def schema_error(request, exc: SchemaError):
        return error(422, "SchemaError", str(exc))

    @app.exception_handler(RequestValidationError)
    async def validation_error(request, exc):
        first = exc.errors()[0] if exc.errors() else {}
        return error(422, "SchemaError", f"{'.'.join(str(p) for p in first.get('loc', []))}: {first.get('msg', '')}")

    @app.exception_handler(RoverPinError)
    async def input_error(request, exc: RoverPinError):
        from ..cli._common import cli_message

        return error(400, type(exc).__name__, cli_message(exc))

    @app.exception_handler(Exception)
    async def bug(request, exc: Exception):
        LOG.exception("rover-pin bug while serving %s %s", request.method, request.url.path)
        return error(500, "InternalError", "rover-pin failed on this request; the server log has the details")

    def rover_path(value) -> str:
        from ..shipped import SHIPPED_ROVERS, shipped_urdf

        if not isinstance(value, str):
            raise ApiError(422, "SchemaError", "rover: give a shipped rover's name or an uploaded rover's id")
        if value in SHIPPED_ROVERS:
            return str(shipped_urdf(value))
        record = store.rover(value)
        if record is None:
            raise ApiError(404, "NotFound", f"unknown rover {value!r}; GET /rovers lists them")
        return record["path"]

    def soil_value(value) -> str:
        from ..terramechanics import LIBRARY

        if value in LIBRARY:
            return value
        record = store.soil(value) if isinstance(value, str) else None
        if record is None:
            raise ApiError(404, "NotFound", f"unknown soil {value!r}; GET /soils lists them")
        return record["path"]

    def argv_for(command: str, body: dict) -> list[str]:
        body = dict(body)
        positional = []
        if "rover" in body:
            positional.append(rover_path(body.pop("rover")))
        elif command.split()[0] not in ("wheel", "report", "fit") and command != "study juno":
            raise ApiError(422, "SchemaError", "rover: required (a shipped rover's name or an uploaded rover's id)")
        if "soil" in body:
            body["soil"] = soil_value(body["soil"])
        if "soils" in body:  # study alpha's further soils: each from the library or the store, never a server path
            names = body["soils"].split(",") if isinstance(body["soils"], str) else body["soils"]
            if not isinstance(names, list):
                raise ApiError(422, "SchemaError", "soils: a list of soil names or ids")
            body["soils"] = ",".join(soil_value(name) for name in names)
        return body_to_argv(command, body, positional)

    async def json_body(request: Request) -> dict:
        try:
            body = await request.json()
        except ValueError as e:
            raise ApiError(422, "SchemaError", f"the body is not JSON ({e})") from e
        if not isinstance(body, dict):
            raise ApiError(422, "SchemaError", "the body must be a JSON object")
        return body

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
        import json

        from ..terramechanics.soil import _toml_loads, soil_from_mapping, soil_to_toml

        data = await request.body()
        if len(data) > MAX_SOIL_BYTES:
            raise ApiError(413, "TooLarge", f"the soil is {len(data)} bytes; the limit is {MAX_SOIL_BYTES}")
        try:
            text = data.decode("utf-8")
            mapping = json.loads(text) if "json" in request.headers.get("content-type", "") else _toml_loads(text)
        except ValueError as e:
            raise ApiError(400, "SoilError", f"the soil is neither valid JSON nor TOML ({e})") from e
        table = mapping.get("soil", mapping) if isinstance(mapping, dict) else None
        if not isinstance(table, dict):
            raise ApiError(400, "SoilError", "expected a [soil] table or an object of soil fields")
        soil = soil_from_mapping(table, name=table.get("name", "uploaded"), source="uploaded soil")
        record = store.add_soil(soil.name, soil_to_toml(soil))
        return {"id": record["id"], "name": record["name"], "soil": soil.to_dict()}

    def mirror(command: str):
        async def handler(request: Request):
            argv = argv_for(command, await json_body(request))
            return await run_in_threadpool(run_command, argv)  # off the event loop: requests run side by side

        handler.__name__ = f"post_{command}"
        schema = body_schema(command, rover=command != "wheel")
        app.post(f"/{command}", summary=f"the '{command} --json' contract, synchronously", openapi_extra={
            "requestBody": {"required": True, "content": {"application/json": {"schema": schema}}}})(handler)

    for command in ("analyze", "wheel", "stability"):
        mirror(command)

    @app.post("/view", response_class=HTMLResponse, summary="the Meshcat scene of 'view --html' (a page)")
    async def view(request: Request):
        import tempfile

        argv = argv_for("view", await json_body(request))
        with tempfile.TemporaryDirectory() as folder:
            page = Path(folder) / "view.html"
            await run_in_threadpool(run_text_command, [*argv, "--html", str(page)])  # a second or two, off the loop
            return page.read_text(encoding="utf-8")

    @app.post("/scene", summary="the scene of 'view' as Meshcat commands (view --commands), for a page showing it")
    async def scene(request: Request):
        import json
        import tempfile

        argv = argv_for("view", await json_body(request))
        with tempfile.TemporaryDirectory() as folder:
            target = Path(folder) / "scene.json"
            await run_in_threadpool(run_text_command, [*argv, "--commands", str(target)])
            return json.loads(target.read_text(encoding="utf-8"))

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
        argv = argv_for(command, body)
        if command == "fit":
            argv = ["fit", "data.csv", *argv[1:], "--out", "soil.toml", "--plot", "fit.png"]
        argv += {"simulate": ["--out", "run.npz", "--csv"], "report": ["--out", "report"]}.get(
            command, ["--out", "study"] if command.startswith("study") else [])
        if command.startswith("study") and command != "study juno":  # one cache of finished points for all jobs
            argv += ["--cache", str(store.folder / "study-cache")]
        if any("--json" in a.option_strings for a in subcommand_parser(command)._actions):
            argv.append("--json")
        _parser().parse_args(argv)  # a body the CLI would refuse is refused now, not in the worker
        return {"id": store.add_job(command, {"argv": argv, "request": body}, files)}

    @app.get("/jobs/{job_id}")
    def get_job(job_id: str):
        job = store.job(job_id)
        if job is None:
            raise ApiError(404, "NotFound", f"unknown job {job_id!r}")
        folder = store.job_folder(job_id)
        files = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()
                       and not p.name.endswith(".part") and ".tmp" not in p.name and p.name not in ("progress",)
                       and "cache" not in p.relative_to(folder).parts)
        warnings = (job["result"] or {}).get("warnings", []) if isinstance(job["result"], dict) else []
        return {"id": job_id, "command": job["kind"], "status": job["status"], "progress": job["progress"],
                "worker_pid": job["pid"] if job["status"] == "running" else None,
                "worker_pgid": job.get("pgid") if job["status"] == "running" else None,
                "warnings": warnings, "result": job["result"] if job["status"] == "done" else None,
                "error": job["error"], "files": files}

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

    return app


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
                     "wheels": [w.joint for w in rover.wheels], "shipped": True}
    return out


def _public(records: list[dict]) -> list[dict]:
    """Rover records without their server paths."""
    return [{"id": r["id"], "name": r["name"], "sha256": r["sha256"], "wheels": r["wheels"]} for r in records]
