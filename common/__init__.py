"""Shared by the station and the machine: the wire and the law.

The wire messages (``messages``, msgpack, validated) and their Zenoh keys (``keys``), the one
module that opens Zenoh sessions (``transport``), latency statistics (``latency``), link
impairment for experiments (``impairment``), the fixed-rate loop (``rate``), config loading
(``config``); the control law (``control_law``, pure functions of the paper's Eqs. 2–6), its
config and readings (``law_config``), Fig. 5's classifier (``classifier``), the glove's and the
boom–arm linkage's geometry (``glove``, ``kinematics``) and the axes (``axes``).

Imports neither ``master`` nor ``slave``.
"""
