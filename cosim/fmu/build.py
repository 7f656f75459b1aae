"""Build a co-simulation FMU from a model's C sources: :func:`build_fmu`.

The FMU is the wrapper core (``c/fmu_core.c``), the binding of one FMI
version (``c/fmi2_api.c`` or ``c/fmi3_api.c``), the model's C files and the
generated ones (the variable table, layouts, CasADi code), compiled at
export time with this machine's C compiler against the standard FMI headers
that fmpy ships. ``sources/`` carries all of them (and, for FMI 3, the
build description) so that ``fmpy compile`` rebuilds the binary elsewhere.
The shared library needs only the C runtime and libm.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path

from dynamics.atomic_file import atomic_write

from ..exceptions import CompilerNotFound, FmuExportError
from .model_description import PLATFORMS, FmuInfo, build_description, model_description
from .variables import TIME, Variable, c_table

#: The wrapper's own files, shipped in every FMU's sources/.
CORE_HEADERS = ("fmu_model.h", "fmu_core.h")
CORE_SOURCES = ("fmu_core.c",)
BINDINGS = {2: "fmi2_api.c", 3: "fmi3_api.c"}
#: Compilers looked for when $CC is not set.
COMPILERS = ("cc", "gcc", "clang")
_TOKEN_NAMESPACE = uuid.UUID("6f1d3c1e-2d1a-4d64-9a67-3b1f8f3c5a10")


def c_source(name: str) -> str:
    """A C file of the package's ``c/`` folder, as text."""
    return resources.files(__package__).joinpath("c").joinpath(name).read_text("utf-8")


def find_compiler() -> list[str]:
    """The C compiler command: ``$CC`` if set, else the first of :data:`COMPILERS`.

    Raises:
        CompilerNotFound: None is on the PATH.
    """
    env = os.environ.get("CC")
    if env:
        command = shlex.split(env)
        if command and shutil.which(command[0]):
            return command
        raise CompilerNotFound((env,))
    for name in COMPILERS:
        path = shutil.which(name)
        if path:
            return [path]
    raise CompilerNotFound(COMPILERS)


def fmi_headers() -> Path:
    """The folder of the standard FMI 2.0 and 3.0 C headers (fmpy's copy)."""
    import fmpy  # an export-time dependency only

    folder = Path(fmpy.__file__).parent / "c-code"
    if not (folder / "fmi2Functions.h").is_file():
        raise FmuExportError(f"fmpy's FMI headers are missing from {folder}")
    return folder


def platform_folder(fmi_version: int) -> str:
    """``binaries/<folder>`` of this machine for an FMI version."""
    key = (platform.system(), platform.machine())
    if key not in PLATFORMS:
        raise FmuExportError(f"no FMI platform name for {key[0]} on {key[1]}")
    return PLATFORMS[key][0 if fmi_version == 2 else 1]


def _library_suffix() -> str:
    return {"Darwin": ".dylib", "Windows": ".dll"}.get(platform.system(), ".so")


def _compile(compiler: list[str], sources: Path, files: Sequence[str], out: Path):
    command = [
        *compiler,
        "-std=c99",
        "-O2",
        "-fPIC",
        "-shared",
        # only the FMI functions (marked by the FMI headers) are exported, so
        # several FMUs of skyscale load side by side in one process
        "-fvisibility=hidden",
        f"-I{sources}",
        f"-I{fmi_headers()}",
        *(str(sources / f) for f in files),
        "-o",
        str(out),
        "-lm",
    ]
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        tail = "\n".join(result.stderr.strip().splitlines()[-15:])
        raise FmuExportError(f"the C compiler failed ({shlex.join(command)}):\n{tail}")


def build_fmu(
    path: str | Path,
    *,
    model_identifier: str,
    model_name: str,
    description: str,
    variables: Sequence[Variable],
    model_sources: Sequence[str],
    generated: Mapping[str, str],
    fmi_version: int = 2,
    step_size: float = 0.02,
    version: str = "0",
) -> Path:
    """Compile and zip a co-simulation FMU; return its path.

    Args:
        path: The ``.fmu`` to write; an existing file is replaced only by the
            complete new one, and only once everything has been built.
        model_identifier: C identifier and binary name.
        model_name: Name in modelDescription.xml.
        description: One line on what it does.
        variables: The variable table (value reference = index); ``time``
            (:data:`~cosim.fmu.variables.TIME`) is appended.
        model_sources: The model's C files in the package's ``c/`` folder.
        generated: Generated files, name → text (headers and C files).
        fmi_version: 2 or 3.
        step_size: Default communication step [s].
        version: skyscale's version, for generationTool.

    Raises:
        FmuExportError: Bad arguments, or the compiler failed.
        CompilerNotFound: No C compiler.
    """
    if fmi_version not in BINDINGS:
        raise FmuExportError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    if not model_identifier.isidentifier():
        raise FmuExportError(f"model identifier {model_identifier!r} is not a C name")
    variables = [*variables, TIME]
    out = Path(path)
    if out.suffix != ".fmu":
        raise FmuExportError(f"{out}: an FMU's file name ends in .fmu")
    if out.is_dir() or not out.parent.is_dir():
        raise FmuExportError(f"{out}: not a file in an existing folder")
    compiler = find_compiler()
    texts = {name: c_source(name) for name in (*CORE_HEADERS, *CORE_SOURCES)}
    texts[BINDINGS[fmi_version]] = c_source(BINDINGS[fmi_version])
    texts.update({name: c_source(name) for name in model_sources})
    texts.update(generated)
    digest = hashlib.sha256()
    for name in sorted(texts):
        digest.update(name.encode() + b"\0" + texts[name].encode() + b"\0")
    digest.update(repr([(v.name, v.causality, v.start) for v in variables]).encode())
    token = "{" + str(uuid.uuid5(_TOKEN_NAMESPACE, digest.hexdigest())) + "}"
    texts["fmu_variables.c"] = c_table(variables, model_name, token)
    c_files = sorted(n for n in texts if n.endswith(".c"))
    info = FmuInfo(
        model_identifier=model_identifier,
        model_name=model_name,
        description=description,
        token=token,
        sources=tuple(c_files),
        step_size=step_size,
        version=version,
    )
    xml = model_description(variables, info, fmi_version)
    binary = f"binaries/{platform_folder(fmi_version)}/{model_identifier}"
    binary += _library_suffix()
    with tempfile.TemporaryDirectory(prefix="skyscale-fmu-") as tmp:
        sources = Path(tmp) / "sources"
        sources.mkdir()
        for name, text in texts.items():
            (sources / name).write_text(text, encoding="utf-8")
        library = Path(tmp) / "library"
        _compile(compiler, sources, c_files, library)
        with (
            atomic_write(out, "wb") as f,
            zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as archive,
        ):
            archive.writestr("modelDescription.xml", xml)
            archive.write(library, binary)
            for name in sorted(texts):
                archive.writestr(f"sources/{name}", texts[name])
            if fmi_version == 3:
                archive.writestr(
                    "sources/buildDescription.xml", build_description(info)
                )
    return out
