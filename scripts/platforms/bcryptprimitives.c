/* SPDX-License-Identifier: GPL-3.0-or-later
 *
 * bcryptprimitives.dll for Wine 8, tests only (never shipped): Rust's std (1.78 and later) gets its
 * random numbers (HashMap seeds) from ProcessPrng in bcryptprimitives.dll, which Wine 8 lacks, so
 * every Rust program built for Windows fails to start under it. This DLL forwards ProcessPrng to
 * advapi32's SystemFunction036 (RtlGenRandom), which Wine has. scripts/_cross.sh builds it with
 * mingw-w64 and copies it into the test Wine prefix's system32.
 */
#include <windows.h>

BOOLEAN WINAPI SystemFunction036(PVOID buffer, ULONG length);

__declspec(dllexport) BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T length) {
    while (length > 0) {
        ULONG chunk = length > 0x10000000 ? 0x10000000 : (ULONG)length;
        if (!SystemFunction036(data, chunk)) return FALSE;
        data += chunk;
        length -= chunk;
    }
    return TRUE;
}
