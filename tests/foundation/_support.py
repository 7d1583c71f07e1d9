"""Paths shared by the foundation tests."""

from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
PROJECT_VENV = REPO_ROOT / ".venv"
PACKAGE_NAMES = ("mbc_plant", "mbc_daq", "mbc_profiles")
"""In dependency order: mbc_plant <- mbc_daq <- mbc_profiles."""
