"""Wire catalogue: section and material data of contact wires, messenger wires and droppers.

Every value carries a provenance tag:
[C] primary source, [S] secondary (a public code or summary), [U] unconfirmed or estimated,
[D] derived here (the formula is given).

Derivations used below (solid round wire of diameter d unless stated):
``I = pi d^4 / 64``, ``J = 2 I``, ``G = E / (2 (1 + nu))`` with nu = 0.3, ``EA = E A``.
For stranded wires (messengers, droppers) bending and torsional stiffness are far below the solid
values because the strands slide; the values given are order-of-magnitude estimates [U] and matter
little because the tension dominates the transverse stiffness (T = 16 kN against EI = 130 N m^2 gives a
bending length sqrt(EI/T) of 0.09 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType


@dataclass(frozen=True)
class WireType:
    """Section and material data of one wire type (SI units).

    Attributes
    ----------
    name : str
    mass_per_length_kg_m : float
    ea_N : float
        Axial stiffness E A.
    ei_Nm2 : float
        Bending stiffness, equal in both planes.
    gj_Nm2 : float
        Torsional stiffness.
    diameter_m : float
        Outer diameter (aerodynamic drag, torsional inertia).
    thermal_expansion_1_K : float
        Coefficient of linear thermal expansion.
    provenance : str
        Where each value comes from, with its tag.
    section_area_m2 : float or None
        Nominal cross-section (the wear of a contact wire takes it off this); None where the catalogue gives
        none (then the round section ``pi d^2 / 4`` [D]).
    """

    name: str
    mass_per_length_kg_m: float
    ea_N: float
    ei_Nm2: float
    gj_Nm2: float
    diameter_m: float
    thermal_expansion_1_K: float
    provenance: str
    section_area_m2: float | None = None

    @property
    def nominal_area_m2(self) -> float:
        """``section_area_m2``, or ``pi d^2 / 4`` where the catalogue gives none (m^2)."""
        return self.section_area_m2 if self.section_area_m2 is not None else 0.25 * math.pi * self.diameter_m**2

    @property
    def polar_radius_sq_m2(self) -> float:
        """I_p / A = d^2 / 8 for a solid round section (m^2)."""
        return self.diameter_m**2 / 8.0


CATALOGUE: MappingProxyType[str, WireType] = MappingProxyType(
    {
        w.name: w
        for w in (
            WireType(
                name="EN50318-contact",
                mass_per_length_kg_m=1.35,
                ea_N=1.4e7,
                ei_Nm2=195.0,
                gj_Nm2=150.0,
                diameter_m=0.0132,
                thermal_expansion_1_K=17e-6,
                provenance=(
                    "EN 50318:2002 reference contact wire. mass 1.35 kg/m, EI 195 N m^2 [S] "
                    "(EN 50318:2002 reconstruction, one public code repository); EA 1.4e7 N [D] = 1.2e11 Pa x 120 mm^2 (CuAg 120); "
                    "diameter 13.2 mm [U] (AC-120 nominal); GJ 150 N m^2 [D] = G J with "
                    "G = E/2.6 and J = 2 EI/E; alpha 17e-6/K [U] (copper); section 120 mm^2 [U] (CuAg 120, as for EA)"
                ),
                section_area_m2=120e-6,
            ),
            WireType(
                name="EN50318-messenger",
                mass_per_length_kg_m=1.07,
                ea_N=1.2e7,
                ei_Nm2=131.7,
                gj_Nm2=100.0,
                diameter_m=0.014,
                thermal_expansion_1_K=17e-6,
                provenance=(
                    "EN 50318:2002 reference messenger. mass 1.07 kg/m, EI 131.7 N m^2 [S] "
                    "(EN 50318:2002 reconstruction, one public code repository); EA 1.2e7 N [U] (Bz 120 mm^2 stranded, E about 1e11 Pa); "
                    "diameter 14 mm [U]; GJ 100 N m^2 [U]; alpha 17e-6/K [U] (bronze)"
                ),
            ),
            WireType(
                name="EN50318-dropper",
                mass_per_length_kg_m=0.117,
                ea_N=1.0e7,
                ei_Nm2=0.01,
                gj_Nm2=0.01,
                diameter_m=0.0045,
                thermal_expansion_1_K=17e-6,
                provenance=(
                    "Dropper of the EN 50318 reference. mass 0.117 kg/m [S] (the benchmark of Bruni et al., "
                    "Vehicle System Dynamics 53(3), 2015). EA 1.0e7 N [U] chosen axially stiff on purpose: the standard "
                    "gives the dropper stiffness as a whole (1e5 N/m in tension), which catsim puts in "
                    "the slack clamp spring, so the dropper wire itself must add little compliance "
                    "(1e7 N over 1 m is 100x the clamp). EI, GJ 0.01 N m^2 [U] (flexible stranded "
                    "Bz 10 mm^2); diameter 4.5 mm [U]; alpha 17e-6/K [U]"
                ),
            ),
            WireType(
                name="GT110",
                mass_per_length_kg_m=0.99,
                ea_N=1.3e7,
                ei_Nm2=130.0,
                gj_Nm2=100.0,
                diameter_m=0.0123,
                thermal_expansion_1_K=17e-6,
                provenance=(
                    "Grooved hard-copper trolley wire 110 mm^2 (RTRI, paper Table 1). mass about "
                    "0.99 kg/m, EA about 1.3e7 N, EI about 130 N m^2, alpha 17e-6/K [D] "
                    "(estimates for Japanese wire types); diameter 12.3 mm [U]; GJ 100 N m^2 [D] = E/2.6 x 2I; section 110 mm^2 [C] (the wire's name in the "
                    "paper's Table 1)"
                ),
                section_area_m2=110e-6,
            ),
            WireType(
                name="St90",
                mass_per_length_kg_m=0.73,
                ea_N=1.4e7,
                ei_Nm2=20.0,
                gj_Nm2=15.0,
                diameter_m=0.012,
                thermal_expansion_1_K=11.5e-6,
                provenance=(
                    "Stranded steel messenger 90 mm^2 (RTRI, paper Table 1). mass about 0.73 kg/m, "
                    "EA about 1.4e7 N, alpha 11.5e-6/K [D] (estimates for Japanese wire types); EI 20 N m^2, GJ 15 N m^2 "
                    "[U] ('small (stranded)' in the estimates for Japanese wire types); diameter 12 mm [U]"
                ),
            ),
            WireType(
                name="PHC110",
                mass_per_length_kg_m=0.99,
                ea_N=1.3e7,
                ei_Nm2=130.0,
                gj_Nm2=100.0,
                diameter_m=0.0123,
                thermal_expansion_1_K=17e-6,
                provenance=(
                    "Precipitation-hardened Cu-alloy contact wire 110 mm^2 (paper Table 2). mass about "
                    "0.99 kg/m, EA about 1.3e7 N, EI about 130 N m^2, alpha 17e-6/K [D] "
                    "(estimates for Japanese wire types); diameter 12.3 mm [U]; GJ [D] as GT110; section 110 mm^2 [C] "
                    "(the wire's name in the paper's Table 2)"
                ),
                section_area_m2=110e-6,
            ),
            WireType(
                name="PH150",
                mass_per_length_kg_m=1.35,
                ea_N=1.6e7,
                ei_Nm2=30.0,
                gj_Nm2=20.0,
                diameter_m=0.016,
                thermal_expansion_1_K=17e-6,
                provenance=(
                    "Stranded Cu-alloy messenger 150 mm^2 (paper Table 2). mass about 1.35 kg/m, EA "
                    "about 1.6e7 N, alpha 17e-6/K [D] (estimates for Japanese wire types); diameter 16.0 mm (19/3.2 mm "
                    "strand) [S]; EI 30, GJ 20 N m^2 [U] ('small')"
                ),
            ),
            WireType(
                name="St180",
                mass_per_length_kg_m=1.46,
                ea_N=2.8e7,
                ei_Nm2=40.0,
                gj_Nm2=30.0,
                diameter_m=0.0175,
                thermal_expansion_1_K=11.5e-6,
                provenance=(
                    "Stranded steel messenger 180 mm^2 of the Shinkansen compound catenary [U] (recollection; "
                    "not in shared/reference). mass 1.46 kg/m, EA 2.8e7 N [D] = twice St90's estimates "
                    "(0.73 kg/m, 1.4e7 N: the same strand at twice the section); alpha 11.5e-6/K [D] as St90; "
                    "diameter 17.5 mm [U] (19 strands of 3.5 mm); EI 40, GJ 30 N m^2 [U] ('small (stranded)')"
                ),
            ),
            WireType(
                name="BzII35",
                mass_per_length_kg_m=0.31,
                ea_N=3.6e6,
                ei_Nm2=1.0,
                gj_Nm2=1.0,
                diameter_m=0.0075,
                thermal_expansion_1_K=17e-6,
                provenance=(
                    "Stitch wire, stranded bronze (Bz II) 35 mm^2: the type of the Y-stitch on ADIF's C-350 "
                    "line [C] (adif.es, 'Catenary C-350'). mass 0.31 kg/m [D] = 8900 kg/m^3 x 34.4 mm^2 "
                    "(7 strands of 2.5 mm) x 1.02 for the lay; EA 3.6e6 N [D] = 1.05e11 Pa x 34.4 mm^2 "
                    "(E of stranded bronze [U]); diameter 7.5 mm [D] (7 x 2.5 mm); EI, GJ 1 N m^2 [U] "
                    "(stranded: far below the solid 15 N m^2, and negligible against 3 kN of tension); "
                    "alpha 17e-6/K [U] (bronze)"
                ),
            ),
            WireType(
                name="RTRI-dropper",
                mass_per_length_kg_m=0.1,
                ea_N=1.0e7,
                ei_Nm2=0.01,
                gj_Nm2=0.01,
                diameter_m=0.0045,
                thermal_expansion_1_K=17e-6,
                provenance=(
                    "Floating dropper of the RTRI cases [U]: no data in the paper; mass 0.1 kg/m, "
                    "diameter 4.5 mm estimated; EA, EI, GJ as EN50318-dropper (stiff axially, "
                    "clamp spring 1e5 N/m carries the dropper compliance, as in the paper)"
                ),
            ),
        )
    }
)


def wire_type(name: str) -> WireType:
    """Look a wire type up by name.

    Raises
    ------
    KeyError
        With the list of known names.
    """
    try:
        return CATALOGUE[name]
    except KeyError:
        raise KeyError(f"unknown wire type {name!r}; known: {', '.join(sorted(CATALOGUE))}") from None
