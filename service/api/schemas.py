"""Request and response bodies of the REST API (the OpenAPI schema is generated from these)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, Strict, field_validator

from service.config import RunConfig
from service.errors import InvalidValue

State = Literal["pending", "running", "paused", "stopped", "failed", "finished"]
# The largest integer a JSON number holds exactly (JavaScript's MAX_SAFE_INTEGER): no frame
# gets near it, and clients that parse JSON numbers as doubles see it as written.
MAX_INT = 2**53 - 1


class CreateRun(RunConfig):
    """A RunConfig, plus how many frames to train (none: until stopped)."""

    # strict: JSON's 0 is no boolean, "3" no number; the schema says so and so does the API
    model_config = ConfigDict(strict=True, json_schema_extra={"examples": [{
        "env_id": "CartPole-v1", "seed": 1, "hidden_sizes": [32], "replay_capacity": 2000,
        "block_size": 500, "learning_starts": 500, "total_frames": 3000}]})

    # a JSON array is a tuple here (strict mode alone would want a Python tuple)
    hidden_sizes: tuple[Annotated[int, Strict()], ...] = Field(
        default=RunConfig.model_fields["hidden_sizes"].default, strict=False)
    guard_detectors: tuple[Annotated[str, Strict()], ...] | None = Field(
        default=None, strict=False, description="a subset of the detectors (default: all)")
    # inline only: a path would have the server read files its caller names
    guard_profile: dict[str, Any] | None = Field(
        default=None, description="the guard's thresholds: detectors.Profile's fields inline "
                                  "(a path is refused: the server reads no files)")
    total_frames: int | None = Field(default=None, ge=1, le=MAX_INT)

    @field_validator("guard_profile", mode="before")
    @classmethod
    def _inline_only(cls, value: Any) -> Any:
        if isinstance(value, str):
            raise InvalidValue("guard_profile", value, "the API takes a profile inline (a JSON "
                                                       "object of its fields), not a file path")
        return value

    def config(self) -> RunConfig:
        return RunConfig(**self.model_dump(exclude={"total_frames"}))


class RestoreRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"frame": 0}]})
    frame: int = Field(ge=0, le=MAX_INT, description="the first frame to throw away")
    mode: Literal["exact", "paper"] | None = Field(
        default=None, description="default: the run's restore_mode")


class ErrorBody(BaseModel):
    status: int
    error: str = Field(description="the error's class, e.g. InvalidValue, RunNotFound")
    message: str
    field: str | None = None
    value: Any = None
    errors: list[dict[str, Any]] = Field(default_factory=list)


class ReplayWindow(BaseModel):
    oldest_frame: int
    newest_frame: int
    size: int
    capacity: int


class CheckpointSummary(BaseModel):
    count: int
    oldest_frame: int | None
    newest_frame: int | None


class GuardOut(BaseModel):
    detectors: list[str] = Field(description="the detectors the guard runs, in causal order")
    source: str = Field(description="where its profile came from: inline, file, calibrated "
                                    "(calibrate_steps), shipped (for the env id) or default "
                                    "(derived from the model)")
    profile: dict[str, Any] = Field(description="the thresholds in use (detectors.Profile's "
                                                "fields; null energy tolerances: derived from "
                                                "the model)")


class RunOut(BaseModel):
    id: str
    env_id: str
    state: State
    error: str | None
    created: float
    total_frames: int | None
    frame: int
    episodes: int | None
    updates: int | None
    last_return: float | None
    mean_return: float | None
    loss: float | None
    epsilon: float | None
    fps: float | None
    violations: dict[str, int] = Field(description="violation count by detector")
    restores: int
    replay_window: ReplayWindow | None
    oldest_restorable_frame: int | None
    checkpoints: CheckpointSummary
    storage_bytes: int
    digest: str | None = Field(description="digest of the newest checkpoint")
    digest_frame: int | None
    resumed_from: int | None = Field(description="the frame this worker resumed at")
    update_impl: Literal["native", "python", "pending"] | None = Field(
        description="which implementation runs the learner's update (without a live worker: "
                    "ran, in its last report): native (SAC's and TD3's in C++), python (the "
                    "reference: the DQN family, and SAC or TD3 where the native one cannot "
                    "build), pending (before the first update); null where no worker has "
                    "reported it")
    update_impl_reason: str | None = Field(
        description="why the Python update runs where the native one was wanted (the build's "
                    "error, say); null otherwise")
    torch_threads: int | None = Field(
        description="its worker's torch threads (the daemon's automatic count: two for SAC's "
                    "and TD3's native update while the runs training leave each two cores, one "
                    "otherwise; without a live worker: in its last report); null where no "
                    "worker has reported it")
    guard: GuardOut | None = Field(description="the physics guard in use; null: off")
    config: RunConfig


class RunList(BaseModel):
    runs: list[RunOut]


class MetricPoint(BaseModel):
    frame: int
    episode: int
    episode_return: float | None = Field(description="mean return of episodes ended since "
                                                      "the previous point")
    loss: float | None
    epsilon: float
    fps: float
    t: float = Field(description="when the worker took the sample (Unix time, s)")


class MetricSeries(BaseModel):
    run_id: str
    points: list[MetricPoint]
    next_since: int = Field(description="pass as `since` to get only newer points")


class ViolationOut(BaseModel):
    id: int
    frame: int
    episode: int
    detector: str
    severity: float | None = Field(description="measured / threshold; null: infinite (NaN)")
    message: str
    evidence: dict[str, Any]
    action: str
    restore_id: int | None
    created: float


class CapsuleOut(BaseModel):
    """A violation's capsule: the physics of the steps around it (detectors/capsule.py)."""

    run_id: str
    violation_id: int
    env_id: str | None
    frame: int = Field(description="the violating step")
    first_frame: int = Field(description="the window's first step")
    steps: int = Field(description="steps in the window (states: one more)")
    at: int = Field(description="index of the violating step among the steps")
    complete: bool = Field(description="false: the episode or run ended before the window")
    state_spec: int = Field(description="mj_getState's spec of each state")
    state_size: int
    action_size: int
    bytes: int
    sha256: str
    violations: list[dict[str, Any]] = Field(description="the violating step's violations")
    states_url: str = Field(description="the capsule file (safetensors: states, actions)")
    frame_url: str = Field(description="a rendered state, {k} from 0 to steps")
    clip_url: str = Field(description="all states rendered as a looping GIF")


class ViolationList(BaseModel):
    run_id: str
    violations: list[ViolationOut]
    next_since_id: int


class CheckpointOut(BaseModel):
    frame: int
    digest: str
    bytes: int
    reason: str
    created: float
    replay_size: int


class CheckpointList(BaseModel):
    run_id: str
    checkpoints: list[CheckpointOut]


class RestoreOut(BaseModel):
    id: int
    mode: str
    reason: str
    violation_id: int | None
    target_frame: int
    checkpoint_frame: int | None
    case: int | None
    frame_before: int
    frame_after: int
    frames_discarded: int
    quarantined: int
    weights_source: str
    seconds: float
    reseed: int


class RestoreList(BaseModel):
    run_id: str
    restores: list[RestoreOut]


class DetectorOut(BaseModel):
    name: str
    order: int


class DetectorList(BaseModel):
    detectors: list[DetectorOut]
    profiles: dict[str, dict[str, Any]] = Field(description="shipped thresholds per model")


class Health(BaseModel):
    status: str


class Info(BaseModel):
    version: str
    auth: bool
    auth_reads: bool
    max_concurrent_runs: int
    data_dir: str


class AuditRequest(BaseModel):
    """An audit's options (service/audit/options.py: AuditOptions): `profile` inline only."""

    # strict, as the run's own request: JSON's false is no frame number
    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={
        "examples": [{"action": "none"}, {"detectors": ["tunnelling"], "action": "rollback"}]})
    from_frame: int = Field(default=0, ge=0, le=MAX_INT, description="audit from this frame")
    profile: dict[str, Any] | None = Field(
        default=None, description="a detectors.Profile's fields (default: the run's)")
    detectors: list[str] | None = Field(default=None, description="default: the run's, else all")
    action: Literal["none", "rollback", "repair"] = Field(
        default="none", description="rollback: exact restore before the first violation the "
        "run never saw; repair: its glitched replay rows become dead ends, weights kept")


class AuditViolation(BaseModel):
    frame: int
    episode: int
    detector: str
    severity: float
    message: str
    seen: bool = Field(description="the run has a record of it")


class AuditDivergence(BaseModel):
    frame: int
    field: str
    stored: Any
    resimulated: Any


class AuditResult(BaseModel):
    frames_stored: int
    frames_resimulated: int
    frames_skipped: dict[str, int]
    dead_ends: int
    checkpoints_verified: int
    episodes: int
    divergence: AuditDivergence | None
    violations: list[AuditViolation]
    new_violations: int
    first_new_frame: int | None
    by_detector: dict[str, list[int]] = Field(description="new violations' frames by detector")
    detectors: list[str]
    profile_source: str
    seconds: float
    fps: float
    cannot: str | None
    action: str
    result: dict[str, Any] | None = Field(description="the rollback's restore or the repair")


class AuditJobOut(BaseModel):
    id: int
    run_id: str
    state: Literal["running", "done", "failed"]
    action: str
    frames_done: int
    frames_total: int
    violations_found: int | None = Field(description="new violations, once done")
    divergence: AuditDivergence | None
    started: float
    finished: float | None
    result: AuditResult | None
    error: ErrorBody | None
