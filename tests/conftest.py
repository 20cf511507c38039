"""Shared test set-up: this folder is on sys.path, so test modules can import ``shapes``."""
