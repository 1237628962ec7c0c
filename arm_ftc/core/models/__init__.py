"""Arm models behind one interface (`ArmModel`); `MODELS` maps the `model` parameter to a class."""
from arm_ftc.core.models.base import ArmModel
from arm_ftc.core.models.puma560 import Puma560ShoulderElbow
from arm_ftc.core.models.two_link import TwoLinkArm

MODELS = {'two_link': TwoLinkArm, 'puma560': Puma560ShoulderElbow}


def make_model(name: str) -> ArmModel:
    try:
        return MODELS[name]()
    except KeyError:
        raise ValueError(
            f"unknown model {name!r}; known models: {', '.join(sorted(MODELS))}") from None


__all__ = ['ArmModel', 'MODELS', 'Puma560ShoulderElbow', 'TwoLinkArm', 'make_model']
