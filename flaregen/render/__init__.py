"""Rendering: light sources, spectra, the native renderer's driver, images and metrics.

The names below are imported on first use (:mod:`flaregen.lazy`)."""

from ..lazy import lazy_exports

_LAZY = {
    "ImageMetrics": ("compare", "ImageMetrics"),
    "compare_images": ("compare", "compare_images"),
    "difference_image": ("compare", "difference_image"),
    "RenderResult": ("driver", "RenderResult"),
    "RenderSettings": ("driver", "RenderSettings"),
    "render_image": ("driver", "render_image"),
    "render_scene": ("driver", "render_scene"),
    "read_exr": ("images", "read_exr"),
    "read_exr_header": ("images", "read_exr_header"),
    "tone_map": ("images", "tone_map"),
    "write_exr": ("images", "write_exr"),
    "write_png": ("images", "write_png"),
    "GhostRanking": ("ranking", "GhostRanking"),
    "rank_ghosts": ("ranking", "rank_ghosts"),
    "PointLight": ("scene", "PointLight"),
    "Session": ("session", "Session"),
}
__getattr__, __dir__ = lazy_exports(__name__, _LAZY)

__all__ = ["GhostRanking", "ImageMetrics", "PointLight", "RenderResult", "RenderSettings",
           "Session", "compare_images", "difference_image", "rank_ghosts", "read_exr",
           "read_exr_header", "render_image", "render_scene", "tone_map", "write_exr", "write_png"]
