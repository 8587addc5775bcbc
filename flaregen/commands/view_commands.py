"""``flaregen view [LENS]``: the live viewer (a page on 127.0.0.1)."""

from __future__ import annotations

from ..settings import LENS_HELP, add_options, values_from_args

__all__ = ["register"]

VIEW_OPTIONS = ("width", "height", "wavelengths", "degree", "fstop", "blades", "coating",
                "starburst", "threads", "bounces", "select", "ghosts_only")


def _view(args) -> int:
    from ..render.default_source import DEFAULT_SCENE
    from ..render.session import Session
    from ..viewer import bind, serve

    scene = {k: v for k, v in DEFAULT_SCENE.items() if k != "lens"} if args.lens is None else {}
    values = values_from_args(args, VIEW_OPTIONS, defaults={"width": 960, **scene})
    lens = DEFAULT_SCENE["lens"] if args.lens is None else args.lens
    server = bind(args.port)  # a port in use is refused before any work
    try:
        session = Session(lens, lenient=args.lenient, **values)
        print(f"flaregen view: listening on {server.url}; preparing the first frame "
              "(kernels, tables)", flush=True)
        session.render()
    except BaseException:
        server.server_close()
        raise
    serve(server, session)
    return 0


def register(sub) -> None:
    p = sub.add_parser("view", help="a live flare in the browser: drag the light, change "
                                    "f-stop, blades, coating and exposure",
                       description="Serve a page on 127.0.0.1 that shows the flare live. "
                       "Without LENS, the default scene (as `flaregen render`) at 960 px.")
    p.add_argument("lens", nargs="?", default=None,
                   help=f"{LENS_HELP} (default: the default scene)")
    add_options(p, ("port",), defaults=True)
    add_options(p, ("lenient", *VIEW_OPTIONS))
    p.set_defaults(run=_view)
