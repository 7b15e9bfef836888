"""``rover-pin serve``: the HTTP API and the design page (needs the ``serve`` extra: FastAPI and uvicorn)."""

from __future__ import annotations

import errno
import sys


LOOPBACK = ("127.0.0.1", "localhost", "::1")


def bind_listening_socket(host: str, port: int):
    """A listening TCP socket on (host, port), with SO_REUSEADDR as uvicorn sets it, so that the connections a
    crashed server left in TIME_WAIT do not hold the port; port 0 takes a free one. Another process listening on
    the port is an :class:`~rover_pin.errors.OptionError` (never a silent move to another port)."""
    import socket

    from ..errors import OptionError

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as e:
        raise OptionError("--host", host, f"not an address of this machine ({e.strerror})") from None
    family, _, _, _, address = infos[0]
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(address)
        sock.listen(2048)
    except OSError as e:
        sock.close()
        if e.errno == errno.EADDRINUSE:
            raise OptionError("--port", port, f"port {port} on {host} is in use by another process; stop it, or "
                              "choose another --port (0 takes a free one)") from None
        raise OptionError("--port", port, f"cannot bind {host}:{port} ({e.strerror})") from None
    sock.set_inheritable(False)
    return sock


def _url(host: str, port: int) -> str:
    return f"http://[{host}]:{port}/" if ":" in host else f"http://{host}:{port}/"


def _cmd_serve(args) -> int:
    from ..errors import InputError, OptionError

    if args.host not in LOOPBACK and not args.token:
        raise OptionError("--host", args.host, "binding beyond this machine needs --token TOKEN (every request then "
                          "needs 'Authorization: Bearer TOKEN')")
    try:
        import uvicorn

        from ..service.app import create_app
    except ImportError as e:
        raise InputError(f"the service needs its extra ({e.name} is missing): pip install 'rover-pin[serve]'") from e
    sock = bind_listening_socket(args.host, args.port)
    port = sock.getsockname()[1]
    try:
        app = create_app(args.data, token=args.token, workers=args.workers)
        print(f"rover-pin serving on {_url(args.host, port)} (API docs at /docs, data in "
              f"{app.state.store.folder}); Ctrl-C stops", flush=True)
        _Server(uvicorn.Config(app, host=args.host, port=port, log_level="warning")).run(sockets=[sock])
    finally:
        sock.close()
    print("rover-pin serve: stopped", file=sys.stderr)
    return 0


def _server_class():
    import contextlib
    import signal

    import uvicorn

    class Server(uvicorn.Server):
        """uvicorn's server, stopping on Ctrl-C or SIGTERM without re-raising the signal afterwards (so a clean stop
        exits with status 0, as the other subcommands do)."""

        @contextlib.contextmanager
        def capture_signals(self):
            previous = {s: signal.signal(s, self.handle_exit) for s in (signal.SIGINT, signal.SIGTERM)}
            try:
                yield
            finally:
                for s, handler in previous.items():
                    signal.signal(s, handler)

    return Server


def _Server(config):  # noqa: N802 - a class made on first use (uvicorn is an optional dependency)
    return _server_class()(config)
