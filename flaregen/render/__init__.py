"""Rendering: light sources, spectra, the native renderer's driver, images and metrics."""

from .compare import ImageMetrics, compare_images, difference_image
from .driver import RenderResult, RenderSettings, render, render_scene
from .images import read_exr, read_exr_header, tone_map, write_exr, write_png
from .scene import PointLight
from .session import Session

__all__ = ["ImageMetrics", "PointLight", "RenderResult", "RenderSettings", "Session",
           "compare_images", "difference_image", "read_exr", "read_exr_header", "render",
           "render_scene", "tone_map", "write_exr", "write_png"]
