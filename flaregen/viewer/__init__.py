"""``flaregen view``: a live flare in the browser, served from this machine.

:func:`serve` keeps one :class:`~flaregen.render.session.Session` of a lens warm and serves
a page (``page.html``) on 127.0.0.1 where the light is dragged and the f-stop, blades,
coating and exposure change while the frame time is shown (:mod:`.server`, :mod:`.frames`).
"""

from __future__ import annotations

import math
import signal
import sys

from .frames import Frame, FrameMaker, FrameRequest, parse_query
from .server import HOST, ViewerServer, bind

__all__ = ["HOST", "Frame", "FrameMaker", "FrameRequest", "ViewerServer", "bind", "parse_query",
           "serve", "viewer_info"]


def viewer_info(session) -> dict:
    """What the page needs: the lens, image size and scale, the reach of the field, and the
    starting light and settings."""
    from ..lens.adjust import f_number, kernel_lens

    s, lens = session.settings, session.lens
    width = s.width or lens.sensor.width_px
    height = s.height or round(width * lens.sensor.height_px / lens.sensor.width_px)
    own = f_number(kernel_lens(lens, s.focus))
    light = session.default_light
    return {"lens": lens.name, "width": width, "height": height,
            "pixel_mm": lens.sensor.width_mm / width, "efl_mm": abs(lens.efl),
            "reach_deg": 0.95 * lens.field_angle_deg, "fstop_min": math.ceil(own * 2) / 2,
            "start": {"tx": light.theta_x_deg, "ty": light.theta_y_deg,
                      "fstop": s.fstop or round(own, 2), "blades": s.blades}}


def serve(server: ViewerServer, session, ready=None) -> None:
    """Serve ``session`` from ``server`` (see :func:`.server.bind`) until Ctrl-C (or
    SIGTERM); ``ready(url)`` is called once frames are served (default: print the address).
    Call from the main thread."""
    server.ready(FrameMaker(session), viewer_info(session))
    say = ready or (lambda url: print(f"flaregen view: serving {url} (Ctrl-C to stop)",
                                      flush=True))

    def stop(signum, frame):  # SIGTERM stops the server as Ctrl-C does
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        say(server.url)
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        print("flaregen view: stopped", file=sys.stderr)
    finally:
        signal.signal(signal.SIGTERM, previous)
        server.server_close()
