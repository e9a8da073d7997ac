#!/usr/bin/env bash
# Test certificates: a CA, a server certificate for 127.0.0.1/localhost and a client certificate,
# all signed by that CA (EC P-256, valid one day). usage: make_certs.sh DIR
set -euo pipefail
D=$1
mkdir -p "$D"
cd "$D"
gen() { openssl ecparam -name prime256v1 -genkey -noout -out "$1.key" 2>/dev/null; }
gen ca
openssl req -x509 -new -key ca.key -days 1 -subj "/CN=shearjam test CA" -out ca.pem 2>/dev/null
for who in server client; do
    gen "$who"
    openssl req -new -key "$who.key" -subj "/CN=$who" -out "$who.csr" 2>/dev/null
    if [ "$who" = server ]; then
        printf 'subjectAltName=IP:127.0.0.1,DNS:localhost\nextendedKeyUsage=serverAuth\n' >"$who.ext"
    else
        printf 'extendedKeyUsage=clientAuth\n' >"$who.ext"
    fi
    openssl x509 -req -in "$who.csr" -CA ca.pem -CAkey ca.key -CAcreateserial -days 1 -extfile "$who.ext" \
        -out "$who.pem" 2>/dev/null
done
