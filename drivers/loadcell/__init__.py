"""SIWAREX WP231 load cell over Modbus TCP (pymodbus)."""

from .wp231 import LoadCell, LoadCellSample, decode_force_n, encode_force_n

__all__ = ["LoadCell", "LoadCellSample", "decode_force_n", "encode_force_n"]
