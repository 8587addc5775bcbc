"""Rendering: light sources, spectra, the native renderer's driver, images and metrics."""

from .compare import ImageMetrics, compare_images, difference_image
from .driver import RenderResult, RenderSettings, render_image, render_scene
from .images import read_exr, read_exr_header, tone_map, write_exr, write_png
from .ranking import GhostRanking, rank_ghosts
from .scene import PointLight
from .session import Session

__all__ = ["GhostRanking", "ImageMetrics", "PointLight", "RenderResult", "RenderSettings",
           "Session", "compare_images", "difference_image", "rank_ghosts", "read_exr",
           "read_exr_header", "render_image", "render_scene", "tone_map", "write_exr", "write_png"]
