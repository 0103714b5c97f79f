"""Job records in Redis (shared by machines): one hash per job, updated by compare-and-set Lua
scripts."""

from __future__ import annotations

import json
import time
from typing import Any

from forcegrasp.service.jobs.base import (
    FINISHED,
    QUEUED,
    RUNNING,
    Doc,
    JobRecord,
)
from forcegrasp.service.jobs.base import RECORD_FIELDS as _COLS

# Compare-and-set scripts: KEYS[1] is the job hash. Each returns 1 when it changed the record.
_LUA_CLAIM = """
if redis.call('HGET', KEYS[1], 'status') ~= 'queued' then return 0 end
redis.call('HINCRBY', KEYS[1], 'attempts', 1)
redis.call('HSET', KEYS[1], 'status', 'running', 'started_at', ARGV[1], 'worker_id', ARGV[2],
           'lease_expires_at', ARGV[3])
redis.call('ZADD', KEYS[2], ARGV[3], ARGV[4])
return 1
"""
_LUA_HEARTBEAT = """
if redis.call('HGET', KEYS[1], 'status') ~= 'running' then return 0 end
if redis.call('HGET', KEYS[1], 'worker_id') ~= ARGV[1] then return 0 end
redis.call('HSET', KEYS[1], 'lease_expires_at', ARGV[2])
if ARGV[3] ~= '' then redis.call('HSET', KEYS[1], 'progress', ARGV[3]) end
redis.call('ZADD', KEYS[2], ARGV[2], ARGV[4])
return 1
"""
_LUA_FINISH = """
if redis.call('HGET', KEYS[1], 'status') ~= 'running' then return 0 end
if redis.call('HGET', KEYS[1], 'worker_id') ~= ARGV[1] then return 0 end
redis.call('HSET', KEYS[1], 'status', ARGV[2], 'result', ARGV[3], 'error', ARGV[4],
           'finished_at', ARGV[5], 'lease_expires_at', '')
if ARGV[2] == 'succeeded' then redis.call('HSET', KEYS[1], 'progress', '1') end
redis.call('ZREM', KEYS[2], ARGV[6])
redis.call('SREM', KEYS[3], ARGV[6])
redis.call('DEL', KEYS[4])
return 1
"""
_LUA_CANCEL = """
local s = redis.call('HGET', KEYS[1], 'status')
if s ~= 'queued' and s ~= 'running' then return 0 end
redis.call('HSET', KEYS[1], 'status', 'cancelled', 'finished_at', ARGV[1], 'lease_expires_at', '',
           'error', ARGV[2])
redis.call('ZREM', KEYS[2], ARGV[3])
redis.call('SREM', KEYS[3], ARGV[3])
redis.call('DEL', KEYS[4])
return 1
"""
_LUA_EXPIRE = """
if redis.call('HGET', KEYS[1], 'status') ~= 'running' then return 0 end
if redis.call('HGET', KEYS[1], 'attempts') ~= ARGV[1] then return 0 end
local lease = tonumber(redis.call('HGET', KEYS[1], 'lease_expires_at'))
if lease == nil or lease >= tonumber(ARGV[2]) then return 0 end
redis.call('ZREM', KEYS[2], ARGV[3])
if ARGV[4] == 'requeue' then
  redis.call('HSET', KEYS[1], 'status', 'queued', 'worker_id', '', 'lease_expires_at', '',
             'enqueued_at', ARGV[2])
else
  redis.call('HSET', KEYS[1], 'status', 'failed', 'error', ARGV[5], 'finished_at', ARGV[2],
             'lease_expires_at', '')
  redis.call('SREM', KEYS[3], ARGV[3])
  redis.call('DEL', KEYS[4])
end
return 1
"""

_FLOATS = ("progress", "created_at", "enqueued_at", "started_at", "finished_at", "lease_expires_at")
_INTS = ("attempts", "max_attempts")
_JSONS = ("params", "error", "result")


class RedisJobStore:
    """Job records as Redis hashes ``{ns}:job:{id}``; indexes: ``{ns}:jobs`` (zset by creation),
    ``{ns}:active`` (set of queued/running ids), ``{ns}:leases`` (zset by lease expiry)."""

    def __init__(self, url: str, namespace: str = "forcegrasp") -> None:
        import redis  # the server extra

        self.r = redis.Redis.from_url(url, decode_responses=False)
        self.ns = namespace
        self._claim = self.r.register_script(_LUA_CLAIM)
        self._heartbeat = self.r.register_script(_LUA_HEARTBEAT)
        self._finish = self.r.register_script(_LUA_FINISH)
        self._cancel = self.r.register_script(_LUA_CANCEL)
        self._expire = self.r.register_script(_LUA_EXPIRE)

    def _k(self, *parts: str) -> str:
        return ":".join((self.ns, *parts))

    def _keys(self, job_id: str) -> list[str]:
        return [
            self._k("job", job_id),
            self._k("leases"),
            self._k("active"),
            self._k("payload", job_id),
        ]

    @staticmethod
    def _decode(h: Any) -> JobRecord | None:
        if not h:
            return None
        d: dict[str, Any] = {k.decode(): v.decode() for k, v in h.items()}
        for k in _FLOATS:
            d[k] = float(d[k]) if d.get(k) not in (None, "") else None
        d["progress"] = d["progress"] or 0.0
        for k in _INTS:
            d[k] = int(d[k])
        for k in _JSONS:
            d[k] = json.loads(d[k]) if d.get(k) not in (None, "") else None
        d["worker_id"] = d.get("worker_id") or None
        return JobRecord(**d)

    def create(self, job: JobRecord, payload: bytes) -> None:
        mapping: dict[Any, Any] = {}
        for k in _COLS:
            v = getattr(job, k)
            if k in _JSONS:
                v = json.dumps(v) if v is not None else ""
            mapping[k] = "" if v is None else str(v)
        p = self.r.pipeline(transaction=True)
        p.set(self._k("payload", job.id), payload)
        p.hset(self._k("job", job.id), mapping=mapping)
        p.zadd(self._k("jobs"), {job.id: job.created_at})
        p.sadd(self._k("active"), job.id)
        p.execute()

    def get(self, job_id: str) -> JobRecord | None:
        return self._decode(self.r.hgetall(self._k("job", job_id)))

    def payload(self, job_id: str) -> bytes | None:
        v: Any = self.r.get(self._k("payload", job_id))
        return bytes(v) if v is not None else None

    def _many(self, ids: Any) -> list[JobRecord]:
        p = self.r.pipeline(transaction=False)
        for i in ids:
            p.hgetall(self._k("job", i.decode() if isinstance(i, bytes) else i))
        return [r for r in map(self._decode, p.execute()) if r is not None]

    def list_jobs(self, limit: int = 100, status: str | None = None) -> list[JobRecord]:
        if status is None:
            return self._many(self.r.zrevrange(self._k("jobs"), 0, int(limit) - 1))
        out: list[JobRecord] = []
        start, page = 0, max(100, int(limit))
        while len(out) < limit:
            ids = self.r.zrevrange(self._k("jobs"), start, start + page - 1)
            if not ids:
                break
            out.extend(j for j in self._many(ids) if j.status == status)
            start += page
        return out[:limit]

    def count_active(self) -> int:
        return int(self.r.scard(self._k("active")))

    def claim(self, job_id: str, worker_id: str, lease_s: float) -> JobRecord | None:
        now = time.time()
        ok = self._claim(keys=self._keys(job_id)[:2], args=[now, worker_id, now + lease_s, job_id])
        return self.get(job_id) if ok else None

    def heartbeat(
        self, job_id: str, worker_id: str, lease_s: float, progress: float | None = None
    ) -> bool:
        args: list[Any] = [
            worker_id,
            time.time() + lease_s,
            "" if progress is None else progress,
            job_id,
        ]
        return bool(self._heartbeat(keys=self._keys(job_id)[:2], args=args))

    def finish(
        self, job_id: str, worker_id: str, status: str, result: Doc = None, error: Doc = None
    ) -> bool:
        args: list[Any] = [
            worker_id,
            status,
            json.dumps(result) if result is not None else "",
            json.dumps(error) if error is not None else "",
            time.time(),
            job_id,
        ]
        return bool(self._finish(keys=self._keys(job_id), args=args))

    def cancel(self, job_id: str) -> JobRecord | None:
        err = json.dumps({"code": "cancelled", "message": "cancelled by the client"})
        self._cancel(keys=self._keys(job_id), args=[time.time(), err, job_id])
        return self.get(job_id)

    def expired(self, now: float) -> list[JobRecord]:
        ids = self.r.zrangebyscore(self._k("leases"), "-inf", f"({now}")
        return [j for j in self._many(ids) if j.status == RUNNING]

    def requeue_expired(self, job_id: str, attempts: int, now: float) -> bool:
        args: list[Any] = [attempts, now, job_id, "requeue", ""]
        return bool(self._expire(keys=self._keys(job_id), args=args))

    def fail_expired(self, job_id: str, attempts: int, now: float, error: dict[str, Any]) -> bool:
        args: list[Any] = [attempts, now, job_id, "fail", json.dumps(error)]
        return bool(self._expire(keys=self._keys(job_id), args=args))

    def stale_queued(self, older_than: float) -> list[JobRecord]:
        ids = list(self.r.smembers(self._k("active")))
        return [j for j in self._many(ids) if j.status == QUEUED and j.enqueued_at < older_than]

    def touch_enqueued(self, job_id: str, now: float) -> bool:
        key = self._k("job", job_id)
        if self.r.hget(key, "status") != QUEUED.encode():
            return False
        self.r.hset(key, "enqueued_at", str(now))
        return True

    def purge_finished(self, before: float) -> int:
        n = 0
        ids = self.r.zrangebyscore(self._k("jobs"), "-inf", before)
        for j in self._many(ids):
            if j.status in FINISHED and (j.finished_at or 0) < before:
                self.r.delete(self._k("job", j.id))
                self.r.zrem(self._k("jobs"), j.id)
                n += 1
        return n

    def ping(self) -> bool:
        try:
            return bool(self.r.ping())
        except Exception:
            return False

    def close(self) -> None:
        self.r.close()
