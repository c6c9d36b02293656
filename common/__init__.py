"""Shared by every teleforce process: config loading, clocks, (later) wire messages.

Imports neither ``master`` nor ``slave``.
"""
