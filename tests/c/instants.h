/* The instants every period_ns from 0, as crates/model/src/schedule.rs
 * decides them: whether t_ns is one (next_ns caches the first instant not
 * before the last time asked about). For the test sensors of tests/c. */
#ifndef ATITUDE_TEST_INSTANTS_H
#define ATITUDE_TEST_INSTANTS_H
#include <stdint.h>

static int is_instant(uint64_t *next_ns, uint64_t period_ns, uint64_t t_ns) {
    uint64_t p = period_ns;
    if (t_ns > *next_ns || t_ns + p <= *next_ns) *next_ns = (t_ns / p + (t_ns % p != 0)) * p;
    return t_ns == *next_ns;
}

#endif
