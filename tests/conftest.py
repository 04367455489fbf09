import os

# One XLA thread: bit-reproducible results (set before anything imports JAX).
os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)
os.environ.setdefault("MUJOCO_GL", "egl")
