# Snakemake profile for a SLURM cluster (snakemake >= 8 with
# snakemake-executor-plugin-slurm; `make snakemake-deps` installs both):
#
#   cd pipelines && snakemake --profile profiles/slurm --config pfem=$PWD/../target/release/pfem
#
# A sweep's runs are short (seconds to a few minutes each), far shorter than
# the time SLURM takes to schedule a job, so they are not one job each: the
# rules `run` and `separation` are one group, and up to 12 of those runs go
# into one SLURM job (group-components), run one after the other on the cpus
# the job asks for. The figure and the tables run in the submitting process
# (localrules would do the same; they take a second).
#
# Preemption: a job killed by the scheduler (preempt, time limit, node
# failure) is retried (`retries`); the rule `run` continues the killed
# run's folder ({output}.part) with `pfem resume`, so the work done before
# the kill is kept (see the rule's comment in ../../Snakefile). Use a
# preemptible partition by setting slurm_partition (and slurm_extra, e.g.
# "--qos=preemptible --requeue") below.
executor: slurm
jobs: 50
retries: 3
latency-wait: 60
printshellcmds: true
rerun-incomplete: true
groups:
  - run=sweep
  - separation=sweep
group-components:
  - sweep=12
default-resources:
  slurm_partition: "compute"   # your cluster's partition
  runtime: 30                  # minutes per job (a group job asks for the sum of its runs' runtimes when they run one after the other)
  mem_mb: 2000
  cpus_per_task: 1
  slurm_extra: "''"
