"""Thermal camera (FLIR T640) exports: readers, L1 / A1 / A2 statistics, folder watcher."""

from .flir import CameraFileError, Thermogram, read_export, read_flir_jpeg, read_flir_jpeg_flyr, read_temperature_csv

__all__ = ["CameraFileError", "Thermogram", "read_export", "read_flir_jpeg", "read_flir_jpeg_flyr",
           "read_temperature_csv"]
