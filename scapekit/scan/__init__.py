"""Scan loading: a body scan file read, checked, and brought into the model frame."""

from ._load import Scan as Scan, ScanFrame as ScanFrame, load_scan as load_scan
