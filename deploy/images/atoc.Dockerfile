# The atoc image without a registry: the host's release binary on the debootstrap base that
# deploy/build-images.sh imports (atoc-base). The same runtime as deploy/Dockerfile's second stage.
# Its build context is a staging folder the script fills (the binary, the entrypoint, deploy/zenoh),
# so no credential can enter it.
FROM atoc-base:bookworm
RUN groupadd --system --gid 10001 atoc \
    && useradd --system --uid 10001 --gid atoc --home-dir /atoc --shell /usr/sbin/nologin atoc \
    && mkdir -p /atoc/runs \
    && chown -R atoc:atoc /atoc
COPY atoc /usr/local/bin/atoc
COPY docker-entrypoint.sh /usr/local/bin/atoc-entrypoint
COPY zenoh/ /atoc/deploy/zenoh/
USER atoc
WORKDIR /atoc
VOLUME ["/atoc/runs"]
EXPOSE 7447
ENV RUST_LOG=info,zenoh=warn
ENTRYPOINT ["atoc-entrypoint"]
CMD ["--help"]
