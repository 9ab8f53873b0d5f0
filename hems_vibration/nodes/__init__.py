"""The ROS 2 nodes: thin shells over the numerical core (one module per node)."""

from hems_vibration.threads import limit_blas_threads

# every node executable imports this package before numpy: one BLAS thread per node
# process (hems_vibration.threads says why and what it measured)
limit_blas_threads()
