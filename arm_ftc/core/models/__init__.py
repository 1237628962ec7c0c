"""
Arm models behind one interface (`ArmModel`); `make_model` builds one by its `model` name.

`MODELS` holds the closed-form models, which take no options; "urdf" is `urdf.UrdfArm`, any arm
from a URDF through Pinocchio, imported only when asked for (Pinocchio takes a while to load).
"""
from arm_ftc.core.models.base import ArmModel
from arm_ftc.core.models.puma560 import Puma560ShoulderElbow
from arm_ftc.core.models.two_link import TwoLinkArm

MODELS = {'two_link': TwoLinkArm, 'puma560': Puma560ShoulderElbow}
MODEL_NAMES = tuple(sorted(MODELS)) + ('urdf',)


def make_model(name: str, **options) -> ArmModel:
    """Build the model called `name`; `options` go to UrdfArm (arm_ftc.core.models.urdf)."""
    if name == 'urdf':
        from arm_ftc.core.models.urdf import UrdfArm
        return UrdfArm(closed_forms=MODELS, **options)
    try:
        return MODELS[name]()
    except KeyError:
        raise ValueError(
            f"unknown model {name!r}; known models: {', '.join(MODEL_NAMES)}") from None


__all__ = ['ArmModel', 'MODELS', 'MODEL_NAMES', 'Puma560ShoulderElbow', 'TwoLinkArm',
           'make_model']
