"""``modelDescription.xml`` (FMI 2.0 and 3.0 co-simulation) and the FMI 3.0
build description, written from an FMU's variable table.

Both versions describe the same scalar variables (value reference = index)
with units and descriptions. Parameters are fixed (set before
initialisation), inputs hold their start value until set, and outputs have
an exact start value (what they hold before the first step) and no direct
feedthrough (``dependencies=""``): an output changes only in ``doStep``, so
a master may wire outputs to inputs in a loop without an algebraic loop.
"""

from __future__ import annotations

import datetime
from collections.abc import Sequence
from dataclasses import dataclass

from lxml import etree

from ..exceptions import FmuExportError
from .variables import Variable, check_table

#: Log categories, in the order of the wrapper's FMU_LOG_CATEGORIES.
LOG_CATEGORIES = (
    ("logStatusWarning", "flagged samples and other warnings"),
    ("logStatusError", "calls out of order and bad arguments"),
    ("logEvents", "detected changes (grasp, release) and gated samples"),
)

#: FMI 2 platform folder and FMI 3 platform tuple of this machine's binary.
PLATFORMS = {
    ("Linux", "x86_64"): ("linux64", "x86_64-linux"),
    ("Linux", "aarch64"): ("linux64", "aarch64-linux"),
    ("Darwin", "x86_64"): ("darwin64", "x86_64-darwin"),
    ("Darwin", "arm64"): ("darwin64", "aarch64-darwin"),
    ("Windows", "AMD64"): ("win64", "x86_64-windows"),
}


@dataclass(frozen=True)
class FmuInfo:
    """What the description says about the FMU besides its variables.

    Args:
        model_identifier: C identifier, the binary's file name.
        model_name: Human-readable name.
        description: One line on what the FMU does.
        token: FMI 2 GUID / FMI 3 instantiation token (``{...}``).
        sources: C source files under ``sources/`` that build the binary.
        step_size: Default communication step [s].
        version: skyscale's version, for ``generationTool``.
    """

    model_identifier: str
    model_name: str
    description: str
    token: str
    sources: tuple[str, ...]
    step_size: float
    version: str


_FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def _start_text(var: Variable) -> str:
    if var.type == "Boolean":
        return "true" if var.start else "false"
    if var.type == "Integer":
        return str(int(var.start))
    return repr(var.start)


def _variability(var: Variable) -> str:
    # outputs change only at communication points: discrete
    if var.causality == "parameter":
        return "fixed"
    if var.causality == "independent":
        return "continuous"
    return (
        "continuous" if var.type == "Real" and var.causality == "input" else "discrete"
    )


def _units(variables: Sequence[Variable]) -> list[str]:
    return sorted({v.unit for v in variables if v.unit})


def _root(info: FmuInfo, fmi_version: int) -> etree._Element:
    common = {
        "modelName": info.model_name,
        "description": info.description,
        "generationTool": f"skyscale {info.version}",
        "generationDateAndTime": datetime.datetime.now(datetime.timezone.utc)
        .replace(microsecond=0)
        .isoformat()
        .replace("+00:00", "Z"),
        "variableNamingConvention": "structured",
    }
    if fmi_version == 2:
        return etree.Element(
            "fmiModelDescription",
            fmiVersion="2.0",
            guid=info.token,
            numberOfEventIndicators="0",
            **common,
        )
    return etree.Element(
        "fmiModelDescription",
        fmiVersion="3.0",
        instantiationToken=info.token,
        **common,
    )


def model_description(
    variables: Sequence[Variable], info: FmuInfo, fmi_version: int
) -> bytes:
    """The ``modelDescription.xml`` of a co-simulation FMU, as UTF-8 bytes.

    Raises:
        FmuExportError: ``fmi_version`` is not 2 or 3, or the table is bad.
    """
    if fmi_version not in (2, 3):
        raise FmuExportError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    check_table(variables)
    root = _root(info, fmi_version)
    # FMI 2 spells the state capabilities "FMUstate", FMI 3 "FMUState"
    state = "FMUstate" if fmi_version == 2 else "FMUState"
    cs = etree.SubElement(
        root,
        "CoSimulation",
        modelIdentifier=info.model_identifier,
        canHandleVariableCommunicationStepSize="true",
        **{f"canGetAndSet{state}": "true", f"canSerialize{state}": "true"},
    )
    if fmi_version == 2:
        files = etree.SubElement(cs, "SourceFiles")
        for name in info.sources:
            etree.SubElement(files, "File", name=name)
    else:
        cs.set("hasEventMode", "false")
        cs.set("providesIntermediateUpdate", "false")
    units = _units(variables)
    if units:
        definitions = etree.SubElement(root, "UnitDefinitions")
        for unit in units:
            etree.SubElement(definitions, "Unit", name=unit)
    categories = etree.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        etree.SubElement(categories, "Category", name=name, description=text)
    etree.SubElement(
        root, "DefaultExperiment", startTime="0.0", stepSize=repr(info.step_size)
    )
    model_variables = etree.SubElement(root, "ModelVariables")
    for vr, var in enumerate(variables):
        attributes = {
            "name": var.name,
            "valueReference": str(vr),
            "description": var.description,
            "causality": var.causality,
            "variability": _variability(var),
        }
        if var.causality == "output":
            attributes["initial"] = "exact"
        # the independent variable has no start value
        start = {} if var.causality == "independent" else {"start": _start_text(var)}
        if fmi_version == 2:
            element = etree.SubElement(model_variables, "ScalarVariable", **attributes)
            typed = etree.SubElement(element, var.type, **start)
            if var.unit:
                typed.set("unit", var.unit)
        else:
            element = etree.SubElement(
                model_variables, _FMI3_TYPES[var.type], **attributes, **start
            )
            if var.unit:
                element.set("unit", var.unit)
    structure = etree.SubElement(root, "ModelStructure")
    if fmi_version == 2:
        outputs = etree.SubElement(structure, "Outputs")
        for vr, var in enumerate(variables):
            if var.causality == "output":
                etree.SubElement(outputs, "Unknown", index=str(vr + 1), dependencies="")
    else:
        for vr, var in enumerate(variables):
            if var.causality == "output":
                etree.SubElement(
                    structure, "Output", valueReference=str(vr), dependencies=""
                )
    return etree.tostring(
        root, xml_declaration=True, encoding="UTF-8", pretty_print=True
    )


def build_description(info: FmuInfo) -> bytes:
    """``sources/buildDescription.xml`` of an FMI 3.0 FMU (``fmpy compile``)."""
    root = etree.Element("fmiBuildDescription", fmiVersion="3.0")
    config = etree.SubElement(
        root, "BuildConfiguration", modelIdentifier=info.model_identifier
    )
    files = etree.SubElement(config, "SourceFileSet", language="C99")
    for name in info.sources:
        etree.SubElement(files, "SourceFile", name=name)
    etree.SubElement(config, "Library", name="m")
    return etree.tostring(
        root, xml_declaration=True, encoding="UTF-8", pretty_print=True
    )
