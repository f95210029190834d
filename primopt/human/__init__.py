"""Human reaching: the arm model of a person, their recorded movements and the benchmark on them.

One concept per module:

- :mod:`primopt.human.model`: a person's 6-joint arm (URDF) from body measurements and
  de Leva (1996) segment parameters, placed on the measurements;
- :mod:`primopt.human.readers`: Vicon marker and joint-angle CSV exports, C3D files;
- :mod:`primopt.human.signals`: gap filling, zero-lag low-pass, the arm frame, alignment;
- :mod:`primopt.human.static`: the static trial: joint centres, the shoulder frame;
- :mod:`primopt.human.trials`: one trial mapped onto the arm convention, time-normalised;
- :mod:`primopt.human.markers`: C3D trials: the marker map, angles from markers;
- :mod:`primopt.human.segments`: a marker trial cut into its reaches (outbound, return);
- :mod:`primopt.human.calibration`: a person's arm model fitted to their markers;
- :mod:`primopt.human.importer`: the UE-ADL folder into one recorded database;
- :mod:`primopt.human.bench`: the leave-one-participant-out benchmark of reach queries.

The names of :mod:`primopt.human.model` are importable from here (as before the package),
loaded on first use so that ``primopt.human.bench`` stays light for the CLI parser;
May use: :mod:`primopt.lazy` (the submodules say what they use).
"""

from primopt.lazy import lazy_names

#: The names of :mod:`primopt.human.model` served from the package.
__getattr__, __dir__, __all__ = lazy_names(
    __name__,
    """
    model: SIDES DE_LEVA DE_LEVA_LENGTHS_MM JOINTS TIP_FRAME BASE_FRAME Subject read_subjects
    model: Segment arm_segments BasePlacement ArmGeometry fit_base_placement model_name
    model: human_urdf write_human_urdf new_person is_human_urdf human_arm
    model: ANATOMICAL_RANGES_DEG anatomical_limits widened_limits
    """,
)
