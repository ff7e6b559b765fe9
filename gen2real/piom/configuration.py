"""PIOM's configuration: the model's architecture, its losses' weights, the perturbations and
augmentations of its training data, its training and the stage's backend. Every setting has its
default and its description here (``gen2real config piom`` prints them); profiles overlay sizes
and counts.

The paper's section "Physics-aware Interaction Optimization Model" is the specification; where a
setting is the paper's, its description says so, and where the paper leaves a number open (the
scaling range, the perturbation sizes) the description says where ours comes from.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from gen2real.config_base import Range, _Config, check_range


class PIOMModelConfig(_Config):
    """The network (gen2real/piom/modeling.py). Changing any of these makes a new model: a
    checkpoint records the one it was trained with and loading checks it."""

    hand_points: int = Field(128, ge=16, description="V, skin points of the hand cloud (input and loss)")
    object_points: int = Field(256, ge=16, description="M, mesh surface points of the object cloud (input and loss)")
    hand_keypoints: int = Field(
        8,
        ge=1,
        description="K^H, farthest-point-sampled centres of the hand's tokens (8: 16 cost 1.6× the time of a "
        "training step and of inference, measured; the per-frame attention dominates)",
    )
    object_keypoints: int = Field(8, ge=1, description="K^O, farthest-point-sampled centres of the object's tokens")
    neighbours: int = Field(16, ge=1, description="points gathered by each ball query")
    radius_m: float = Field(0.05, gt=0.0, description="m, ball-query radius around each centre")
    dim: int = Field(64, ge=8, description="d, the hidden feature width of every token")
    heads: int = Field(4, ge=1, description="attention heads of the cross-attention, PGCA and temporal layers")
    pgca_layers: int = Field(1, ge=0, description="self-attention layers of PGCA inside each frame")
    temporal_layers: int = Field(2, ge=1, description="encoder layers of the temporal transformer")
    feedforward: int = Field(128, ge=8, description="width of every transformer layer's feed-forward block")
    local_window: int = Field(
        5,
        ge=1,
        description="frames of the linear view of the neighbours' poses added to the temporal transformer's output "
        "(odd; our addition to the paper's architecture, meant to let the heads smooth before attention has "
        "learned to; in 80-step trials it made no measurable difference yet: an ablation to run)",
    )
    smooth_frames: float = Field(
        1.5,
        ge=0.0,
        description="frames, sigma of the Gaussian the parsed trajectory is smoothed with (weighted by frame "
        "validity, so an unobserved frame is filled from its observed neighbours) before the network sees it; the "
        "heads' residuals apply to the smoothed trajectory (0: to the parsed one). Our addition to the paper's "
        "architecture: per-frame noise is then removed from the first step, and the steps a CPU can afford go to "
        "what needs the geometry (bias, drift, contact)",
    )
    dropout: float = Field(0.0, ge=0.0, lt=1.0, description="dropout in the transformer layers")
    cross_attention: bool = Field(True, description="hand→object and object→hand cross-attention (Table III ablation)")
    pgca: bool = Field(True, description="pose-geometry correspondence attention (Table III ablation)")
    translation_step_m: float = Field(0.05, gt=0.0, description="m per unit of the translation outputs (residuals)")
    joint_step_rad: float = Field(0.3, gt=0.0, description="rad per unit of the joint-angle outputs (residuals)")
    wrist_rotation_frame: Literal["world", "local"] = Field(
        "local",
        description="the frame of the wrist's rotation residual: local (composed on the right, about the hand's "
        "own axes, where the parse's systematic error is constant: a side grasp's wrist rolled ~6 degrees about "
        "the fingers' axis in most fine-tuning pairs; held-out MPJPE of the 8 unreversed hands 16.1 -> 14.5 mm, "
        "penetration 3.6 -> 1.7 mm, measured) or world (on the left; checkpoints from before this setting)",
    )

    @model_validator(mode="after")
    def _heads_divide(self) -> PIOMModelConfig:
        if self.local_window % 2 == 0:
            raise ValueError(f"piom.model.local_window must be odd, got {self.local_window}")
        if self.dim % self.heads:
            raise ValueError(f"piom.model.dim ({self.dim}) must be a multiple of piom.model.heads ({self.heads})")
        return self


class PIOMLossConfig(_Config):
    """The paper's loss weights (L_total = λ_rec L_rec + λ_smooth L_smooth + λ_pene L_pene)."""

    object_points: float = Field(1.0, ge=0.0, description="λ^O, object point-cloud reconstruction (per m)")
    hand_points: float = Field(1.0, ge=0.0, description="λ^H, hand point-cloud reconstruction (per m)")
    joint_angles: float = Field(0.01, ge=0.0, description="λ_JA, squared joint-angle error (per rad²)")
    reconstruction: float = Field(1.0, ge=0.0, description="λ_rec")
    smooth: float = Field(0.001, ge=0.0, description="λ_smooth: reversals of rotation and velocity between frames")
    penetration: float = Field(1.0, ge=0.0, description="λ_pene: depth of hand points inside the object (per m)")
    smooth_eps_m: float = Field(
        0.001,
        gt=0.0,
        description="m per frame; velocities this small count as still in the velocity-direction term (its "
        "cosine's denominator), so noise on a resting object is not a reversal (our addition: the paper's "
        "cosine is undefined at rest)",
    )


class PIOMPerturbConfig(_Config):
    """The paper's perturbations of a clean trajectory (pretraining inputs). The sizes are sigmas; a
    data flow that has parsed fine-tuning pairs replaces them by what the parse stage really gets
    wrong (:func:`gen2real.piom.data.measure_perturbation`); these defaults are that measurement
    on the six paper objects with the defects on (issue 15), rounded."""

    wrist_noise_m: float = Field(0.006, ge=0.0, description="m, Gaussian noise on the wrist position per frame")
    wrist_noise_rad: float = Field(0.06, ge=0.0, description="rad, Gaussian noise on the wrist rotation per frame")
    object_noise_m: float = Field(0.002, ge=0.0, description="m, Gaussian noise on the object position per frame")
    object_noise_rad: float = Field(0.03, ge=0.0, description="rad, Gaussian noise on the object rotation per frame")
    drift_m: float = Field(0.01, ge=0.0, description="m, sigma of the accumulated drift at the clip's end")
    drift_rad: float = Field(0.05, ge=0.0, description="rad, sigma of the accumulated rotation drift at the end")
    bias_m: float = Field(0.012, ge=0.0, description="m, sigma of the constant hand-object position bias")
    bias_rad: float = Field(0.08, ge=0.0, description="rad, sigma of the constant hand-object rotation bias")
    bias_jitter: float = Field(0.2, ge=0.0, description="the bias's slight per-frame jitter, a fraction of the bias")
    joint_noise_rad: float = Field(0.12, ge=0.0, description="rad, Gaussian noise on each joint angle per frame")
    joint_bias_rad: float = Field(0.08, ge=0.0, description="rad, a constant per-sequence error of each joint angle")
    finger_curl_probability: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="chance, per finger and sequence, of the parse's gross finger error: the finger fitted "
        "curled (a constant extra flexion of its three joints). Measured on the parses (issue 15): 16 of 105 "
        "fingers (15 %), 0.6-2.4 rad in all, all toward the palm; training with parsed pairs measures it. 0: none",
    )
    finger_curl_rad: Range = Field(
        (0.6, 2.4), description="rad, range of a curled finger's extra flexion, summed over its three joints"
    )
    invalid_fraction: Range = Field((0.0, 0.3), description="range of the share of frames marked invalid")
    invalid_burst: int = Field(6, ge=1, description="frames, the longest run of invalid frames")
    scale: Range = Field(
        (0.0, 1.5),
        description="range of one factor on every size above, drawn per sequence each time it is perturbed "
        "(our addition: a range from 0 shows the model parses of every quality, good ones included, which it "
        "should leave alone; (1, 1) perturbs at the sizes as given)",
    )

    @model_validator(mode="after")
    def _ranges(self) -> PIOMPerturbConfig:
        check_range("invalid_fraction", self.invalid_fraction)
        check_range("scale", self.scale)
        check_range("finger_curl_rad", self.finger_curl_rad)
        return self


class PIOMAugmentConfig(_Config):
    """The paper's augmentations, applied alike to a training pair's input and target."""

    rotation: Literal["so3", "yaw", "none"] = Field(
        "yaw",
        description="so3: a uniform random rotation (the paper's); yaw: about the vertical only (the default: "
        "aligned trajectories are in a gravity-aligned world frame, and a CPU-sized model learned slower under so3)",
    )
    translation_m: float = Field(0.2, ge=0.0, description="m, sigma of a random translation (the paper's 0.2 m)")
    scale: Range = Field(
        (0.9, 1.1), description="range of the synchronised hand-object scaling (the paper gives none; ±10 % here)"
    )
    time_scale: Range = Field((0.7, 1.3), description="range of the temporal resampling factor (the paper's ×0.7-1.3)")

    @model_validator(mode="after")
    def _ranges(self) -> PIOMAugmentConfig:
        check_range("scale", self.scale)
        check_range("time_scale", self.time_scale)
        return self


class PIOMDataConfig(_Config):
    """The datasets: which objects, how many sequences, the held-out split."""

    train_objects: tuple[str, ...] = Field(
        (
            "002_master_chef_can",
            "004_sugar_box",
            "007_tuna_fish_can",
            "008_pudding_box",
            "009_gelatin_box",
            "013_apple",
            "014_lemon",
            "017_orange",
            "019_pitcher_base",
            "022_windex_bottle",
            "026_sponge",
            "036_wood_block",
            "040_large_marker",
            "054_softball",
            "061_foam_brick",
            "065-a_cups",
        ),
        description="YCB ids the datasets are built from (never the test objects)",
    )
    test_objects: tuple[str, ...] = Field(
        (
            "003_cracker_box",
            "005_tomato_soup_can",
            "011_banana",
            "021_bleach_cleanser",
            "025_mug",
            "035_power_drill",
            "006_mustard_bottle",
            "010_potted_meat_can",
            "024_bowl",
            "077_rubiks_cube",
        ),
        description="held-out YCB ids: the six paper objects (configs/objects.yaml) and four others; no dataset "
        "trains on them (the data flows check it against the catalogue)",
    )
    strategies: tuple[str, ...] = Field(
        (
            "pick up the {object}",
            "grasp the {object} from the side",
            "pick up the {object} from the top",
            "pinch the {object}",
        ),
        description="instructions of the demonstrations ({object}: the object's name)",
    )
    max_train_objects: int = Field(0, ge=0, description="build from the first N train objects only (0: all)")
    max_test_objects: int = Field(0, ge=0, description="evaluate on the first N test objects only (0: all)")
    max_strategies: int = Field(0, ge=0, description="the first N grasp strategies of each object only (0: all)")
    pretrain_seeds: int = Field(4, ge=1, description="seeds per (object, strategy) of the clean pretraining set")
    finetune_seeds: int = Field(1, ge=0, description="seeds per (object, strategy) run through video..align")
    test_seeds: int = Field(1, ge=1, description="seeds per test object of the held-out evaluation")
    workers: int = Field(2, ge=1, description="worker processes the sequences fan out over")
    sdf_spacing_m: float = Field(0.004, gt=0.0, description="m, grid step of each object's signed-distance grid")
    max_wrist_error_deg: float = Field(
        90.0,
        ge=0.0,
        le=180.0,
        description="degrees; fine-tuning leaves out a parsed pair whose wrist rotation is this far from its "
        "GroundTruth's (mean over frames): a hand the parse fitted reversed (~180) is no error a refiner of "
        "small ones can learn to mend. 180: every pair",
    )
    max_object_error_m: float = Field(
        0.05,
        gt=0.0,
        description="m; fine-tuning leaves out a parsed pair whose object is this far from its GroundTruth's "
        "(mean distance of corresponding mesh points over the frames the parse saw it, after the symmetric "
        "object's equivalent pose): a tracker that followed something else (0.3-0.4 m on 5 of 31 pairs "
        "of the default fine-tuning set) teaches corrections no parse of the object needs",
    )

    @model_validator(mode="after")
    def _split(self) -> PIOMDataConfig:
        leak = sorted(set(self.train_objects) & set(self.test_objects))
        if leak:
            raise ValueError(f"piom.data: objects both trained on and held out: {leak}")
        return self


class PIOMTrainConfig(_Config):
    """Training (the paper's Adam 1e-4, batch 16, sequences up to 120 frames)."""

    lr: float = Field(
        5e-4,
        gt=0.0,
        description="Adam learning rate (the paper's is 1e-4, for a GPU's many steps; an hour on a 2-core CPU "
        "is about two thousand steps)",
    )
    batch_size: int = Field(16, ge=1, description="sequences per batch (the paper's 16)")
    max_frames: int = Field(120, ge=8, description="longest training sequence, frames (the paper's 120)")
    pretrain_epochs: int = Field(
        240,
        ge=0,
        description="epochs over the clean set with fresh perturbations (240 × 8 batches of the default set; "
        "against 80, the model moves a clean input 4.6 mm instead of 7.8 and the held-out hand it did not "
        "reverse 16.1 mm instead of 17.3, measured)",
    )
    finetune_epochs: int = Field(200, ge=0, description="epochs over the parsed pairs")
    finetune_lr: float = Field(1e-4, gt=0.0, description="Adam learning rate of fine-tuning")
    schedule: Literal["cosine", "constant"] = Field(
        "cosine",
        description="learning rate over each phase's steps: cosine (a linear warm-up over warmup_fraction of "
        "them, then a cosine decay to min_lr_fraction of the rate) or constant",
    )
    warmup_fraction: float = Field(0.05, ge=0.0, lt=1.0, description="share of a phase's steps spent warming up")
    min_lr_fraction: float = Field(0.05, ge=0.0, le=1.0, description="the cosine's final rate, a fraction of lr")
    grad_clip: float = Field(1.0, gt=0.0, description="gradient norm clip")
    seed: int = Field(0, description="seed of initialisation, batching, perturbation and augmentation")
    threads: int = Field(0, ge=0, description="torch threads while training (0: the process's share)")


class PIOMPhysicsConfig(_Config):
    """The physics step after the network (``gen2real/piom/physics.py``): the refined hand translated,
    frame by frame, out of the object it penetrates. Our addition to the paper, which has only the
    training loss: that loss is a mean over every skin point, so a point millimetres inside costs it
    little, and a simulator or a robot hand needs a hand that does not cross the surface."""

    depenetrate: bool = Field(
        True, description="run the step on the model's output (false: the network's output as it is)"
    )
    margin_m: float = Field(
        0.0005, ge=0.0, le=0.01, description="m, the distance outside the surface every skin point is moved to"
    )
    iterations: int = Field(8, ge=1, description="Gauss-Newton steps (each solves every frame at once)")
    smoothness: float = Field(
        1.0,
        ge=0.0,
        description="weight of the translations' second differences against each frame's mean push (a jump at the "
        "contact's onset would be jerk the truth does not have)",
    )
    damping: float = Field(
        0.1,
        gt=0.0,
        description="weight of the translations' size against each frame's mean push: a frame outside stays put, "
        "and a push is shared with the network's pose (on 4 fine-tuning parses, 0.1: penetration 0.66 -> 0.07 mm "
        "for 0.26 mm of MPJPE; 0.01: -> 0.01 mm for 0.51)",
    )
    max_shift_m: float = Field(
        0.01,
        gt=0.0,
        description="m, the longest translation of a frame (fingers through a handle are not fixed by one)",
    )
    open_fingers: bool = Field(
        True,
        description="before the translation, open each finger inside the object (its joints' flexion toward "
        "the lower limit) until it is out: a grip through a handle is fingers too far closed, which no "
        "translation of the whole hand frees (it pushes the wrist off the handle instead)",
    )
    keep_contact: bool = Field(
        True,
        description="after the translation, curl a finger the refined hand lifted off the surface back onto it "
        "where the parse had it touching (gen2real/piom/physics.py keep_contact)",
    )
    contact_m: float = Field(
        0.005, ge=0.0, description="m, a parsed finger whose distal segment is this close to the surface touches it"
    )
    release_m: float = Field(
        0.005,
        gt=0.0,
        description="m, how much farther off than the parse's the refined finger must be to count as lifted",
    )
    finger_steps: int = Field(
        11, ge=2, description="fractions of a finger's way (to open or closed) tried, 0 to 1 evenly spaced"
    )
    finger_bisections: int = Field(
        5, ge=0, description="halvings of the interval before a finger's first crossing of the surface"
    )
    finger_window: int = Field(
        3, ge=0, description="frames either side over which a finger's fraction is averaged and ramped (no jump)"
    )

    @property
    def active(self) -> bool:
        """Whether the step changes anything (one of its parts is on)."""
        return self.open_fingers or self.depenetrate or self.keep_contact


class PIOMTrainingConfig(_Config):
    """What PIOM's datasets and training read: the network, its losses, the perturbations and
    augmentations, the data and the training. The dataset and training tasks are given only this
    (:meth:`PIOMConfig.for_training`), so that a setting that only applies a trained model (the
    backend, the checkpoint, the physics step) is in no dataset's or checkpoint's cache key."""

    model: PIOMModelConfig = Field(PIOMModelConfig(), description="the network")
    loss: PIOMLossConfig = Field(PIOMLossConfig(), description="the paper's losses and their weights")
    perturb: PIOMPerturbConfig = Field(PIOMPerturbConfig(), description="pretraining perturbations")
    augment: PIOMAugmentConfig = Field(PIOMAugmentConfig(), description="training augmentations")
    data: PIOMDataConfig = Field(PIOMDataConfig(), description="datasets and the held-out split")
    train: PIOMTrainConfig = Field(PIOMTrainConfig(), description="training")


class PIOMConfig(PIOMTrainingConfig):
    """Stage 5: the parsed InteractionTrajectory refined by PIOM."""

    backend: Literal["model", "offset", "off"] = Field(
        "model",
        description="model: the trained PIOM; offset: the paper's 'No PIOM (+Offset)', one constant translation "
        "correcting the hand-object offset at the grasp; off: 'No PIOM' (retarget reads the parsed trajectory)",
    )
    weights: str = Field(
        "shipped",
        description="the model's checkpoint: shipped (gen2real/piom/assets/piom.pt, trained by `gen2real piom "
        "train --profile default`), a .pt path, or a PIOMWeights artifact id in the store",
    )

    @field_validator("backend", mode="before")
    @classmethod
    def _off_from_yaml(cls, value):
        """``--set piom.backend=off``: YAML reads a bare ``off`` as false; it means the backend ``off``."""
        return "off" if value is False else value

    offset_contact_m: float = Field(
        0.0,
        ge=0.0,
        description="offset backend: m left between the hand's nearest skin point and the object at the grasp",
    )
    physics: PIOMPhysicsConfig = Field(PIOMPhysicsConfig(), description="the physics step after the network")

    def for_training(self) -> PIOMTrainingConfig:
        """The settings the dataset and training tasks read (:class:`PIOMTrainingConfig`)."""
        return PIOMTrainingConfig(**{k: getattr(self, k) for k in PIOMTrainingConfig.model_fields})
