# `ray up` cluster config for machines you already have (on-prem, provider: local).
#   # once, on the head machine: the coordinator's API token (read by `docker run --env-file`)
#   sudo mkdir -p /etc/aiea && echo "AIEA_API_TOKEN=$(openssl rand -hex 32)" | sudo tee /etc/aiea/coordinator.env >/dev/null
#   sudo chmod 600 /etc/aiea/coordinator.env
#   ray up deploy/ray-up/cluster.yaml            # head + workers (Docker on each host), then `aiea serve` on the head
#   ssh -N -L 8000:127.0.0.1:8000 ubuntu@10.0.0.10   # the dashboard: http://127.0.0.1:8000/ (deploy/README.md)
#   ray job submit --address http://HEAD_IP:8265 -- python -m workers.job run ... --archive /data/aiea-runs
#   ray down deploy/ray-up/cluster.yaml
# The archive lives on the head machine's disk at /data/aiea-runs (bind-mounted into the
# container); the drivers (the coordinator's runs, Ray jobs) run on the head, workers need no
# shared filesystem (deploy/README.md).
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
  # The head's container gets the coordinator's token as an environment variable (never on a
  # command line, where `ps` would show it).
  head_run_options:
    - --env-file=/etc/aiea/coordinator.env
  # The image's HEALTHCHECK probes the coordinator, which only the head runs.
  worker_run_options:
    - --no-healthcheck

max_workers: 2  # = len(worker_ips) for the local provider
upscaling_speed: 1.0
idle_timeout_minutes: 5

initialization_commands:
  - sudo mkdir -p /data/aiea-runs && sudo chown 1000:1000 /data/aiea-runs

setup_commands: []

# `--system-config`: failure detection in seconds, not minutes (docs/hardening.md, "Partitions").
# After `ray start`: the coordinator (`aiea serve`) on the head, joined to this cluster by
# RAY_ADDRESS, its archive on the head's disk, bound to loopback (reach it through an SSH
# tunnel). Its log is the container user's own (mode 600, not in the shared /tmp); the token
# comes from the environment and is never printed. A shell loop restarts it if it exits (it resumes its runs on every start); the loop's
# pid file lets a second `ray up` replace it.
head_start_ray_commands:
  - ray stop
  - >-
    RAY_USAGE_STATS_ENABLED=0 ray start --head --port=6379 --dashboard-host=0.0.0.0
    --num-cpus=3 --autoscaling-config=~/ray_bootstrap_config.yaml --disable-usage-stats
    --system-config='{"health_check_period_ms":2000,"health_check_timeout_ms":3000,"health_check_failure_threshold":5,"grpc_client_keepalive_time_ms":10000,"grpc_client_keepalive_timeout_ms":5000}'
  - >-
    test -n "$AIEA_API_TOKEN" || { echo "AIEA_API_TOKEN is not set: create /etc/aiea/coordinator.env on the head (deploy/README.md)" >&2; exit 1; };
    umask 077; touch ~/aiea-serve.log && chmod 600 ~/aiea-serve.log;
    if [ -f ~/aiea-serve.pid ]; then kill "$(cat ~/aiea-serve.pid)" 2>/dev/null; sleep 5; fi;
    RAY_ADDRESS=127.0.0.1:6379 RAY_USAGE_STATS_ENABLED=0 setsid nohup sh -c
    'echo $$ > ~/aiea-serve.pid; trap "kill \$child; exit 0" TERM;
    while true; do aiea serve --host 127.0.0.1 --port 8000 --archive /data/aiea-runs --max-concurrent 2 & child=$!; wait $child; sleep 5 & wait $!; done'
    >> ~/aiea-serve.log 2>&1 < /dev/null &

worker_start_ray_commands:
  - ray stop
  - RAY_USAGE_STATS_ENABLED=0 ray start --address=$RAY_HEAD_IP:6379 --disable-usage-stats
