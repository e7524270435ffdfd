"""The hovercraft plant of Karami & Ghasemi (2020), eq. (3), as a native C FMU (FMI 2.0 and 3.0).

``src/`` holds the C sources; :mod:`fmu_plant.variables` reads their variable table,
:mod:`fmu_plant.model_description` writes the model descriptions from it and
:mod:`fmu_plant.build` compiles and packs the FMUs with fmpy's build support.
"""

from fmu_plant.build import FmuBuildError, build_fmu, default_fmu_dir, ensure_fmu

__all__ = ["FmuBuildError", "build_fmu", "default_fmu_dir", "ensure_fmu"]
