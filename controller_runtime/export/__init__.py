"""The controller and the closed loop for other FMI tools: the scenario's sliding-mode controller
as a co-simulation FMU built from the C sources the tick loop runs (controller_fmu), and the
controller with the plant FMU as an SSP (ssp)."""
