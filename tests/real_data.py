"""Where the shared real logs are: `shared/data/real` beside the repository (beside /work/main, or
above a worktree). Tests using them are skipped where that folder is not there."""

from pathlib import Path

REAL = next(
    (p / "shared" / "data" / "real" for p in Path(__file__).resolve().parents
     if (p / "shared" / "data" / "real").is_dir()),
    Path("shared/data/real"),
)  # fmt: skip
