# A Ray cluster for `modrob study` / `modrob optimize --executor ray` on
# machines you already have (the cluster launcher's on-premise provider).
#
#   ray up cluster/ray-cluster.yaml           # starts the head and the workers over ssh
#   ray attach cluster/ray-cluster.yaml       # a shell on the head, then e.g.:
#     modrob study --executor ray --address auto --workers 16 --budget 40 --out out/study
#   ray down cluster/ray-cluster.yaml
#
# Every node needs the same Python, this package and Ray (`pip install
# "modrob-drake[cluster]"` from the same checkout; torch is not needed), and the
# scenario files the run names (systems/, models/ik/ and any terrain spec).
# Only the head writes the output folder.
cluster_name: modrob

provider:
  type: local
  head_ip: 10.0.0.1                  # edit: the head machine
  worker_ips: [10.0.0.2, 10.0.0.3]   # edit: the workers

auth:
  ssh_user: modrob                   # edit: a user that can ssh to every node
  # ssh_private_key: ~/.ssh/id_ed25519

max_workers: 2
upscaling_speed: 1.0
idle_timeout_minutes: 60

# The same checkout on every node (rsynced from where `ray up` runs).
file_mounts:
  ~/modrob_drake: .
rsync_exclude: [out/, .git/, "*.egg-info/", .venv/]

setup_commands:
  - python3 -m venv ~/modrob-venv
  - ~/modrob-venv/bin/pip install -e "$HOME/modrob_drake[cluster]"

# One Ray CPU per core: each evaluation is one single-threaded rollout actor.
head_start_ray_commands:
  - ~/modrob-venv/bin/ray stop
  - ~/modrob-venv/bin/ray start --head --port=6379 --autoscaling-config=~/ray_bootstrap_config.yaml --disable-usage-stats
worker_start_ray_commands:
  - ~/modrob-venv/bin/ray stop
  - ~/modrob-venv/bin/ray start --address=$RAY_HEAD_IP:6379 --disable-usage-stats
