"""The schema as the embedded store had it when the cluster store came: the Run store's
tables, the daemon's records, and the blobs.

Revision ID: 0001
Revises:
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

Int = sa.BigInteger


def _req(name: str, kind: type) -> sa.Column:
    return sa.Column(name, kind(), nullable=False)


def _id() -> sa.Column:
    return sa.Column("id", Int(), primary_key=True, autoincrement=True)


def upgrade() -> None:
    T, D = sa.Text, sa.Double
    op.create_table("runs", sa.Column("id", T(), primary_key=True), _req("env_id", T),
                    _req("created", D), _req("config", T),
                    sa.Column("frame", Int(), nullable=False, server_default=sa.text("0")),
                    sa.Column("pending_reseed", Int()), _req("status", T))
    op.create_table("checkpoints", _req("run_id", T), _req("frame", Int), _req("added", Int),
                    _req("size", Int), _req("digest", T), _req("path", T), _req("sha256", T),
                    _req("bytes", Int), _req("reason", T), _req("created", D),
                    sa.PrimaryKeyConstraint("run_id", "frame"))
    op.create_table("blocks", _req("run_id", T), _req("idx", Int), _req("seq_lo", Int),
                    _req("seq_hi", Int), _req("frame_lo", Int), _req("frame_hi", Int),
                    _req("path", T), _req("sha256", T), _req("bytes", Int),
                    sa.PrimaryKeyConstraint("run_id", "idx"))
    op.create_table("weights", _req("run_id", T), _req("idx", Int), _req("path", T),
                    _req("sha256", T), _req("bytes", Int),
                    sa.PrimaryKeyConstraint("run_id", "idx"))
    op.create_table("violations", _id(), _req("run_id", T), _req("frame", Int),
                    _req("episode", Int), _req("detector", T), sa.Column("severity", D()),
                    _req("message", T), _req("evidence", T), _req("action", T),
                    sa.Column("restore_id", Int()), _req("created", D))
    op.create_index("violations_run", "violations", ["run_id", "frame"])
    op.create_table("restores", _id(), _req("run_id", T), _req("created", D),
                    _req("reason", T), sa.Column("violation_id", Int()), _req("mode", T),
                    _req("target_frame", Int), sa.Column("checkpoint_frame", Int()),
                    sa.Column("paper_case", Int()), _req("frame_before", Int),
                    _req("frame_after", Int), _req("frames_discarded", Int),
                    _req("quarantined", Int), _req("weights_source", T), _req("seconds", D),
                    _req("reseed", Int))
    op.create_table("metrics", _req("run_id", T), _req("frame", Int), _req("episode", Int),
                    _req("episode_return", D), _req("length", Int), _req("epsilon", D))
    op.create_index("metrics_run", "metrics", ["run_id", "frame"])
    op.create_table("quarantine", _id(), _req("run_id", T), _req("frame", Int),
                    _req("episode", Int), _req("reason", T), sa.Column("restore_id", Int()),
                    _req("data", sa.LargeBinary))
    op.create_table("episodes", _req("run_id", T), _req("episode", Int),
                    _req("first_frame", Int), _req("seed", Int),
                    sa.PrimaryKeyConstraint("run_id", "episode"))
    op.create_table("capsules", _req("run_id", T), _req("violation_id", Int),
                    _req("frame", Int), _req("first_frame", Int), _req("steps", Int),
                    _req("at", Int), _req("complete", Int), _req("path", T),
                    _req("sha256", T), _req("bytes", Int),
                    sa.PrimaryKeyConstraint("run_id", "violation_id"))
    op.create_table("daemon_runs", sa.Column("id", T(), primary_key=True), _req("state", T),
                    sa.Column("error", T()), sa.Column("total_frames", Int()),
                    _req("memory_bytes", Int), _req("created", D), _req("updated", D),
                    sa.Column("status", T(), nullable=False, server_default=sa.text("'{}'")),
                    sa.Column("deleted", Int(), nullable=False, server_default=sa.text("0")))
    op.create_table("samples", _req("run_id", T), _req("frame", Int), _req("episode", Int),
                    sa.Column("episode_return", D()), sa.Column("loss", D()),
                    _req("epsilon", D), _req("fps", D), _req("t", D))
    op.create_index("samples_run", "samples", ["run_id", "frame"])
    op.create_table("blobs", _req("run_id", T), _req("path", T), _req("data", sa.LargeBinary),
                    sa.PrimaryKeyConstraint("run_id", "path"))
    # blocks are zlib-compressed and tensors barely compress: store out of line as they are
    op.execute("ALTER TABLE blobs ALTER COLUMN data SET STORAGE EXTERNAL")


def downgrade() -> None:
    for table in ("blobs", "samples", "daemon_runs", "capsules", "episodes", "quarantine",
                  "metrics", "restores", "violations", "weights", "blocks", "checkpoints",
                  "runs"):
        op.drop_table(table)
