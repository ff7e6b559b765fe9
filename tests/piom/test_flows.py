"""PIOM's data and training flows on the quick profile: one object, one strategy, one seed."""

from __future__ import annotations

import pytest

from gen2real.errors import ConfigError

TINY = ["piom.data.max_train_objects=1", "piom.data.max_strategies=1", "piom.data.pretrain_seeds=1",
        "piom.train.pretrain_epochs=1", "collision.method=convex_hull", "video.grasp.restarts=2",
        "video.grasp.iterations=20"]  # fmt: skip


def test_the_split_never_trains_on_a_paper_object():
    from flows.piom import jobs
    from gen2real.config import load_config

    cfg = load_config("quick", ['piom.data.train_objects=["025_mug", "013_apple"]', "piom.data.test_objects=[]"])
    with pytest.raises(ConfigError, match=r"train_objects holds paper objects \['025_mug'\]"):
        jobs("pretrain", cfg)
    cfg = load_config("quick", ['piom.data.test_objects=["025_mug"]'])
    with pytest.raises(ConfigError, match="test_objects must hold every paper object; missing"):
        jobs("test", cfg)
    with pytest.raises(ConfigError, match="kind must be one of pretrain, finetune, test"):
        jobs("train", load_config("quick", []))


def test_every_strategy_of_an_object_gets_an_instruction_that_selects_it():
    from flows.piom import instruction_for
    from gen2real.demo.language import StrategyBook

    book = StrategyBook()
    for oid in ("025_mug", "035_power_drill", "013_apple"):
        for s in book.strategies(oid):
            assert book.choose(oid, instruction_for(oid, s)).name == s.name


def test_a_dataset_is_cached_per_sequence_and_trains_a_checkpoint(prefect_harness, home):
    from flows.piom import piom_dataset_flow, piom_train_flow
    from gen2real.piom.train import load_checkpoint
    from gen2real.store import ArtifactStore

    first = piom_dataset_flow("pretrain", "quick", TINY)
    assert first["pairs"] == 1 and not first["skipped"]
    again = piom_dataset_flow("pretrain", "quick", TINY)
    assert again["dataset"] == first["dataset"]  # every task cached: the same artifact
    trained = piom_train_flow("quick", TINY)
    assert trained["pretrain"]["dataset"] == first["dataset"] and trained["finetune"] is None
    store = ArtifactStore(home.store_url(None), cache_dir=home.root / "cache")
    art = store.get(trained["weights"])
    assert {"piom.pt", "loss.csv", "loss.png", "train.json"} <= set(art.manifest.files)
    assert art.manifest.parents == {"pretrain": first["dataset"]}
    model = load_checkpoint(art.path("piom.pt"))
    assert model.meta["datasets"]["pretrain"] == first["dataset"]
    # a stored dataset given by id prefix trains the same weights without building anything; one of
    # another kind, or no artifact at all, is refused by name
    by_id = piom_train_flow("quick", TINY, pretrain=first["dataset"][:12])
    assert by_id["weights"] == trained["weights"] and by_id["pretrain"]["stored"]
    with pytest.raises(ConfigError, match=r"is a PIOMWeights .*not a pretrain PIOMDataset"):
        piom_train_flow("quick", TINY, pretrain=trained["weights"][:12])
    with pytest.raises(ConfigError, match="no such artifact"):
        piom_train_flow("quick", TINY, pretrain="beef" * 3)
    # a checkpoint file is stored as PIOMWeights, keyed by its content, for Table III to score as a row
    # (`gen2real piom evaluate --weights full=shipped`); an id passes through; a broken file is refused
    import shutil

    from flows.piom import check_variants, stored_weights
    from gen2real.piom.train import CheckpointError
    from gen2real.store.store import sha256_file
    from tasks import Runtime

    runtime = Runtime.create(home, None)
    assert stored_weights(runtime, store, trained["weights"][:12]) == trained["weights"]
    copy = home.root / "elsewhere.pt"
    shutil.copyfile(art.path("piom.pt"), copy)
    imported = stored_weights(runtime, store, str(copy))
    manifest = store.manifest(imported)
    assert manifest.type == "PIOMWeights" and manifest.metrics["sha256"] == sha256_file(copy)
    assert load_checkpoint(store.local_path(imported, "piom.pt")).meta == model.meta
    assert stored_weights(runtime, store, str(copy)) == imported  # cached
    copy.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable PIOM checkpoint"):
        stored_weights(runtime, store, str(copy))
    with pytest.raises(ConfigError, match="variant must be one of"):
        check_variants({"fulll": "shipped"})
