"""Exception hierarchy of underact. Every error built on a builtin, one concern each."""

from __future__ import annotations


class UnderactError(Exception):
    """Base class of every error underact raises on purpose."""


class ModelError(UnderactError, ValueError):
    """A model description is malformed: names the source, the field, the value and the fix."""

    def __init__(
        self,
        message: str,
        *,
        field: str = "",
        value: object = None,
        hint: str = "",
        source: str = "",
    ) -> None:
        self.field = field
        self.value = value
        self.hint = hint
        self.source = source
        self.reason = message
        super().__init__(self._compose())

    def _compose(self) -> str:
        where = ""
        if self.source:
            where += f"{self.source}: "
        if self.field:
            where += f"{self.field}"
            if self.value is not None:
                where += f" = {self.value!r}"
            where += ": "
        text = f"{where}{self.reason}"
        if self.hint:
            text += f" (fix: {self.hint})"
        return text

    def with_source(self, source: str) -> ModelError:
        """Return a copy of this error that also names the file it came from."""
        err = type(self)(self.reason, field=self.field, value=self.value, hint=self.hint, source=source)
        return err

    def under(self, prefix: str) -> ModelError:
        """Return a copy whose field path is prefixed by ``prefix`` (e.g. ``joints[2]``)."""
        field = f"{prefix}.{self.field}" if self.field else prefix
        return type(self)(self.reason, field=field, value=self.value, hint=self.hint, source=self.source)


class ExpressionError(ModelError):
    """An expression in a model file uses a token the restricted grammar does not allow."""


class DerivationError(UnderactError, ValueError):
    """A model is well-formed but the Lagrangian derivation cannot proceed (e.g. T not quadratic)."""


class ClosedFormTooCostly(DerivationError):
    """A chain's closed form is estimated to take longer than allowed; ``seconds`` is the estimate [s]
    and ``cost`` says it in words. :func:`underact.derive.lagrange.model_for` answers it with the
    recursive model."""

    def __init__(self, message: str, *, seconds: float, cost: str) -> None:
        super().__init__(message)
        self.seconds = seconds
        self.cost = cost


class CodegenError(UnderactError, RuntimeError):
    """Code generation could not produce or read back its output (a CasADi or template defect)."""


class TemplatesMissing(CodegenError):
    """The Jinja2 templates are not installed beside the package."""


class OutputRefused(UnderactError, ValueError):
    """An output path cannot be written without losing what the project did not write there."""

    def __init__(self, message: str, *, hint: str = "") -> None:
        super().__init__(f"{message} (fix: {hint})" if hint else message)


class BuildError(UnderactError, RuntimeError):
    """Generated code did not compile or link with the flags it promises to build with."""


class CampaignStopped(UnderactError, RuntimeError):
    """A campaign stopped before its last sample (interrupted, its cluster gone, the disk full): ``finished`` of
    ``total`` samples are in the checkpoint ``checkpoint`` (None: none was kept), which ``--resume`` reuses."""

    def __init__(self, message: str, *, finished: int, total: int, checkpoint: str | None) -> None:
        super().__init__(message)
        self.finished = finished
        self.total = total
        self.checkpoint = checkpoint


class ToolchainMissing(UnderactError, RuntimeError):
    """An external tool (gcc, arm-none-eabi-gcc, qemu-system-arm, …) is not installed: names it and the package."""


class ReferenceUnavailable(UnderactError, ValueError):
    """No independent reference exists for this model or controller, so generated code cannot be judged."""


class SimulationError(UnderactError, RuntimeError):
    """A closed-loop simulation could not proceed (solver failure, a non-finite state)."""


class NotCertified(UnderactError, ValueError):
    """A controller's proof obligation (e.g. the AVSC's bounding basis) does not hold for this model."""
