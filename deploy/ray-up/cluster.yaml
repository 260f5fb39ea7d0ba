# `ray up` cluster config for machines you already have (on-prem, provider: local).
#   ray up deploy/ray-up/cluster.yaml            # start head + workers (Docker on each host)
#   ray job submit --address http://HEAD_IP:8265 -- python -m workers.job run ... --archive /data/aiea-runs
#   ray down deploy/ray-up/cluster.yaml
# The archive lives on the head machine's disk at /data/aiea-runs (bind-mounted into the
# container); the drivers run on the head, workers need no shared filesystem (deploy/README.md).
cluster_name: aiea

provider:
  type: local
  head_ip: 10.0.0.10
  worker_ips: [10.0.0.11, 10.0.0.12]

auth:
  ssh_user: ubuntu
  # ssh_private_key: ~/.ssh/id_rsa

docker:
  image: aiea-service:ray2.60.1-py3.11
  container_name: aiea_ray
  pull_before_run: true
  run_options:
    - --shm-size=4g
    - --ulimit nofile=65536:65536
    - -v /data:/data

max_workers: 2  # = len(worker_ips) for the local provider
upscaling_speed: 1.0
idle_timeout_minutes: 5

initialization_commands:
  - sudo mkdir -p /data/aiea-runs && sudo chown 1000:1000 /data/aiea-runs

setup_commands: []

head_start_ray_commands:
  - ray stop
  - >-
    RAY_USAGE_STATS_ENABLED=0 ray start --head --port=6379 --dashboard-host=0.0.0.0
    --num-cpus=1 --autoscaling-config=~/ray_bootstrap_config.yaml --disable-usage-stats

worker_start_ray_commands:
  - ray stop
  - RAY_USAGE_STATS_ENABLED=0 ray start --address=$RAY_HEAD_IP:6379 --disable-usage-stats
