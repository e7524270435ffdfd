"""acv-cosim: fixed-time terminal sliding mode control (Karami & Ghasemi 2020) of an air-cushion
vehicle, with the plant as an FMU, a fixed-rate runtime, MCAP logs and a MAVLink bridge."""

__version__ = "0.1.0"
