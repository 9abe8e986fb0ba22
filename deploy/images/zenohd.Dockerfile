# The official Zenoh router without pulling eclipse/zenoh: zenohd 1.10.2 as crates.io publishes
# it (`cargo install zenohd --version 1.10.2`), on the debootstrap base. Like the official image,
# its entrypoint is zenohd, so the compose file's `command: ["-c", ...]` works with either.
FROM atoc-base:bookworm
COPY zenohd /usr/local/bin/zenohd
EXPOSE 7447
ENTRYPOINT ["/usr/local/bin/zenohd"]
